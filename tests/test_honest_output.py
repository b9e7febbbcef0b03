"""What the command line prints says what was measured: no success rounded up to 100%
while a failure exists, outcomes in words, a run with a hold chosen per state reported
by its decisions and holds (not "at T = the shortest hold"), the final evaluation
labelled apart from a confirmation, and a search that found nothing workable naming the
settings that bound it from below."""

from __future__ import annotations

import pytest

from sdql import cli, progress
from sdql.learn.selection import report


@pytest.mark.parametrize(
    "rate, shown",
    [(1999 / 2000, "99.95%"), (1.0, "100.0%"), (0.0, "0.0%"), (1 / 20000, "0.01%"), (0.5, "50.0%")],
)
def test_a_rate_is_never_rounded_to_all_or_nothing(rate, shown):
    assert progress.percent(rate) == shown


def test_outcomes_print_as_words():
    outcomes = {"goal": 0, "boundary": 1, "timeout": 1999}
    assert progress.outcome_counts(outcomes) == "1,999 timeouts, 1 boundary"


def test_an_evaluation_of_1999_in_2000_prints_99_95_percent():
    result = {
        "success_rate": 1999 / 2000,
        "success_ci95": [0.9972, 0.99991],
        "episodes": 2000,
        "outcomes": {"goal": 0, "boundary": 1, "timeout": 1999},
    }
    text = cli._evaluation_text(result, lambda t: f"{t:g} s")
    assert text == (
        "greedy success 99.95% (95% interval 99.7%–99.99%, 2,000 rollouts; "
        "1,999 timeouts, 1 boundary)"
    )


ADAPTIVE = [
    "--set",
    "sdql.selection=adaptive",
    "--set",
    "sdql.sample_times=[0.2, 0.4, 0.8]",
    "--set",
    "learning.episodes=300",
    "--set",
    "evaluation.episodes=20",
]


def test_an_adaptive_run_reports_decisions_and_holds_in_train_and_evaluate(tmp_path, capsys):
    out = tmp_path / "adaptive"
    assert cli.main(["train", "robot-sdql", *ADAPTIVE, "--out", str(out)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "adaptive hold per state among 0.2 s, 0.4 s, 0.8 s" in first
    assert "with a hold chosen per state: per episode " in first and "holds chosen: " in first
    assert " at T = " not in first  # no single T acted
    assert cli.main(["evaluate", str(out), "--episodes", "30"]) == 0
    text = capsys.readouterr().out
    assert "30 rollouts" in text and "decisions" in text and "holds chosen: 0.2 s ×" in text


def test_a_search_with_nothing_workable_names_what_bounds_it_from_below():
    selection = {
        "largest_workable": None,
        "search": "auto",
        "candidates": {"0.4": {}, "0.8": {}},
        "finished": True,
    }
    text = report.answer(selection, 0.4)
    assert "the search started at 0.4 s" in text
    assert "sdql.sample_time_low" in text and "learning.h" in text
    ladder = report.answer({**selection, "search": "ladder"}, 0.4)
    assert "the smallest candidate was 0.4 s: add shorter ones to sdql.sample_times" in ladder
