"""The workable study's scoring when its range study grows, and holds in environment steps."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sdql.experiments import config as cfg
from sdql.experiments import range_study as rs
from sdql.experiments import workable_study as ws

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "workable_range.py"


def _row(t: float, seed: int, success: float) -> dict:
    return {
        "sample_time": t,
        "seed": seed,
        "run_seed": 100 + seed,
        "success": success,
        "success_ci95_low": max(success - 0.02, 0.0),
        "success_ci95_high": min(success + 0.02, 1.0),
        "mean_return": -1.0,
        "decisions_per_episode": 10.0,
        "rollouts": 500,
    }


def _pick(seed: int, chosen: float) -> dict:
    return {
        "seed": seed,
        "chosen": chosen,
        "success": 0.99,
        "success_ci95": [0.98, 1.0],
        "confirmed": None,
        "episodes": 9000,
        "wall_time_s": 1.0,
        "check_rollouts": 0,
        "finished": True,
        "ended": None,
        "tried": [chosen],
    }


def _result(times: list[float], success: dict[float, float], picks: list[float]) -> dict:
    """A stored study: three seeds, every seed at ``success[t]``; the auto rule's picks."""
    study = rs.RangeStudy("toy", times, 3, 0.95, 3000)
    study.rows = [_row(t, seed, success[t]) for t in times for seed in range(3)]
    chosen = {"auto": [_pick(seed, t) for seed, t in enumerate(picks)]}
    return ws.score(study, chosen, [1.0, 2.0, 4.0], 10.0, 1.0)


def test_extending_the_grid_moves_the_truth_and_rescores_the_picks():
    result = _result([16.0, 20.0, 24.0], {16.0: 1.0, 20.0: 1.0, 24.0: 0.5}, [45.0, 45.0, 20.0])
    assert result["largest_workable"] == 20.0
    # 45 lies cells beyond the top of the grid 16-24, far from the truth; 20 is exact.
    assert (result["rules"]["auto"]["exact"], result["rules"]["auto"]["neighbour"]) == (1, 0)
    added = [_row(t, seed, s) for t, s in ((40.0, 1.0), (50.0, 0.4)) for seed in range(3)]
    wider = ws.extend(result, added, [2.0] * len(added), 3000)
    assert wider["sample_times"] == [16.0, 20.0, 24.0, 40.0, 50.0]
    assert wider["largest_workable"] == 40.0
    # 45 is in the cell of 40 now (exact); 20 is two cells below it.
    assert (wider["rules"]["auto"]["exact"], wider["rules"]["auto"]["neighbour"]) == (2, 0)
    assert wider["range_episodes"] == 3000 * 5 * 3
    assert wider["range_wall_time_s"] == pytest.approx(10.0 + 12.0)
    assert wider["rules"]["auto"]["seeds"] == result["rules"]["auto"]["seeds"]
    assert wider["hold_step"] == 1.0
    assert wider["added_later"] == [40.0, 50.0]
    # The stored result is left as it was.
    assert result["sample_times"] == [16.0, 20.0, 24.0]


def test_extending_with_runs_that_differ_in_more_than_t_is_refused():
    result = _result([16.0, 20.0], {16.0: 1.0, 20.0: 1.0}, [20.0, 20.0, 20.0])
    full = [_row(40.0, seed, 1.0) for seed in range(3)]
    with pytest.raises(ValueError, match="episodes"):
        ws.extend(result, full, [1.0] * 3, 1000)
    with pytest.raises(ValueError, match="in the range study already"):
        ws.extend(result, [_row(20.0, seed, 1.0) for seed in range(3)], [1.0] * 3, 3000)
    other_seed = [*full[:2], {**full[2], "run_seed": 7}]
    with pytest.raises(ValueError, match="run seed 7"):
        ws.extend(result, other_seed, [1.0] * 3, 3000)
    with pytest.raises(ValueError, match="one run per seed"):
        ws.extend(result, full[:2], [1.0] * 2, 3000)


def test_hold_step_is_the_environment_step_of_a_gymnasium_config():
    assert ws.hold_step(cfg.load("mountaincar-v0")) == 1.0  # inner_dt counts its steps
    assert ws.hold_step(cfg.load("cartpole-v1")) == pytest.approx(0.02)  # CartPole's tau
    assert ws.hold_step(cfg.load("pendulum-constant")) is None  # any T


def test_the_range_figure_labels_holds_in_steps():
    study = rs.RangeStudy("toy", [0.02, 0.04, 0.06], 1, 0.95, 10)
    study.rows = [_row(t, 0, 1.0) for t in study.sample_times]
    fig = study.plot(step=0.02)
    ax = fig.axes[0]
    assert [label.get_text() for label in ax.get_xticklabels()] == ["1", "2", "3"]
    assert "steps" in ax.get_xlabel()
    assert ax.get_title().endswith("largest workable T = 3 steps")
    plt.close(fig)
    study.rows = [_row(t, 0, 1.0 if t == 0.02 else 0.1) for t in study.sample_times]
    fig = study.plot(step=0.02)
    assert fig.axes[0].get_title().endswith("largest workable T = 1 step")
    plt.close(fig)
    fig = study.plot()
    assert fig.axes[0].get_title().endswith("largest workable T = 0.02 s")
    plt.close(fig)


@pytest.fixture(scope="module")
def page_module():
    spec = importlib.util.spec_from_file_location("workable_range", BENCHMARK)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules["workable_range"] = module
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    yield module
    del sys.modules["workable_range"]


def test_the_page_writes_a_gymnasium_systems_holds_as_steps(page_module):
    result = _result([16.0, 20.0, 24.0], {16.0: 1.0, 20.0: 1.0, 24.0: 0.5}, [20.0, 24.0, 16.0])
    text = "\n".join(page_module.system_markdown("mountaincar", result))
    assert "**20 steps**" in text
    assert "| T [steps] |" in text
    assert "T [s]" not in text and " s;" not in text
    # 25% and 20% around the truth, but 4 steps apart: no whole-step reason is given.
    assert "16 steps to 20 steps: 25%" in text
    assert "whole environment steps and these points are one step apart" not in text
    assert "Not workable below the truth" not in text
    assert "added to the stored range study" not in text
    # Exact and neighbour counted apart, and their sum.
    assert "| auto | 0/3 | 1/3 | 2/3 | 3/3 |" in text


def test_the_page_says_when_whole_steps_cannot_be_10_percent_apart(page_module):
    step = 0.02
    times = [step, 2 * step, 3 * step]
    study = rs.RangeStudy("toy", times, 3, 0.95, 3000)
    study.rows = [
        _row(t, seed, s) for t, s in zip(times, (1.0, 1.0, 0.2), strict=True) for seed in range(3)
    ]
    result = ws.score(study, {"auto": [_pick(0, 2 * step)]}, times, 1.0, step)
    text = "\n".join(page_module.system_markdown("cartpole", result))
    assert "**2 steps**" in text
    assert "1 step to 2 steps: 100%; 2 steps to 3 steps: 50%" in text
    assert "one step apart, the finest grid there is" in text
    assert "(1.00×)" not in text and "(3.00×)" in text  # per seed: 9,000 of 3,000


def test_the_page_names_unworkable_points_below_the_truth(page_module):
    success = {16.0: 1.0, 20.0: 0.5, 24.0: 1.0, 28.0: 0.5}
    result = _result([16.0, 20.0, 24.0, 28.0], success, [24.0, 24.0, 24.0])
    text = "\n".join(page_module.system_markdown("mountaincar", result))
    assert "**24 steps**" in text
    assert "Not workable below the truth: 20 steps;" in text


def test_the_page_says_which_grid_points_were_added_later(page_module):
    result = _result([16.0, 20.0], {16.0: 1.0, 20.0: 1.0}, [20.0, 20.0, 20.0])
    wider = ws.extend(result, [_row(24.0, seed, 1.0) for seed in range(3)], [1.0] * 3, 3000)
    text = "\n".join(page_module.system_markdown("mountaincar", wider))
    assert "Grid points 24 steps were added to the stored range study later" in text


def test_the_page_keeps_an_earlier_measurement_and_says_how_it_differed(page_module):
    old = _result([16.0, 20.0], {16.0: 1.0, 20.0: 0.5}, [16.0, 20.0, 20.0])
    old["overrides"] = ["learning.episodes=1000"]
    result = _result([20.0, 24.0], {20.0: 1.0, 24.0: 0.5}, [20.0, 20.0, 24.0])
    result["overrides"] = ["learning.episodes=3000"]
    result["earlier"] = page_module._earlier(old)
    text = "\n".join(page_module.system_markdown("quadrotor", result))
    assert "Every run here with `learning.episodes=3000`." in text
    assert (
        "An earlier measurement with `learning.episodes=1000` (3 seeds, the same seeds, grid "
        "16 steps to 20 steps) found the truth at 16 steps; auto within one grid step on 3/3 "
        "(1 exact)."
    ) in text
    # Stored before the grid was kept: no grid is claimed, the system's own words stand.
    del result["earlier"]["grid"]
    text = "\n".join(page_module.system_markdown("mountaincar", result))
    assert "(3 seeds, the same seeds and grid, initial states from another generator)" in text


def test_the_budget_check_reads_its_runs_in_place_of_the_range_studys(page_module):
    result = _result([16.0, 20.0, 24.0], {16.0: 1.0, 20.0: 1.0, 24.0: 0.5}, [24.0, 24.0, 20.0])
    assert result["largest_workable"] == 20.0
    result["budget_check"] = {"episodes": 9000, "runs": [_row(24.0, k, 1.0) for k in range(3)]}
    text = "\n".join(page_module.system_markdown("mountaincar", result))
    assert "with a whole search's 9,000 episodes instead of one run's 3,000" in text
    assert "at 24 steps, 100.0%, 100.0%, 100.0% (workable)" in text
    # With 9,000 episodes 24 is workable too: the picks at 24 are exact, 20 a neighbour.
    assert (
        "Read in place of the range study's runs at 24 steps (the other grid points keep "
        "their 3,000 episodes), the largest workable T is 24 steps: auto within one grid "
        "step on 3/3 (2 exact)."
    ) in text


def test_a_range_run_trains_a_table_to_its_budget_and_a_network_to_its_first_confirmation(
    tmp_path,
):
    """A table's range run is fixed-T learning judged at the end; a network's stops at its
    first confirmed check and keeps that network (range_study._fixed_t_rule)."""
    table, _ = rs.plan_range("cartpole-v1", [0.02, 0.04], 1, None, [], tmp_path / "t")
    network, _ = rs.plan_range("cartpole-v1-network", [0.02, 0.04], 1, None, [], tmp_path / "n")
    assert {s.config["sdql"]["selection"] for s in table} == {"value"}
    assert {s.config["sdql"]["selection"] for s in network} == {"workable"}
    assert sorted(s.config["sdql"]["sample_times"][0] for s in network) == [0.02, 0.04]
