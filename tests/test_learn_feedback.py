"""Training feedback: ``learn(progress_bar=..., verbose=...)``, the CSV and TensorBoard
loggers, and the runner's messages through :mod:`logging`.

Covers: ``verbose=1`` prints one line per chunk (episodes, the T trained, the workable
search's last check) and ``verbose=0`` nothing; the bar counts the episodes asked for
with an ETA, and a workable search that decides early ends it at its final count; the
same seed learns bit for bit the same with and without bars, lines and observing
callbacks, on SDQL (value rule and workable search), GymSDQL and NetworkSDQL;
CSVLogger appends a row per chunk; TensorBoard is refused in one line naming its
extra, and writes through a SummaryWriter when one is there; the runner's messages
are log records the library does not print, which the command line prints as before.
"""

from __future__ import annotations

import csv
import logging
import sys
import types

import gymnasium as gym
import numpy as np
import pytest
from _network import SMALL_VALUE

from sdql import logs
from sdql.experiments.runner import _Progress
from sdql.learn import (
    SDQL,
    CheckpointCallback,
    CSVLogger,
    EvalCallback,
    GymSDQL,
    QGrid,
    StopTrainingOnSuccessThreshold,
)
from sdql.learn.selection import Workable
from sdql.systems import PlanarRobotParams
from sdql.tasks import PlanarGoalTask

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

PLANT = PlanarRobotParams(tau=0.01)
GRID = QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5))
# tests/test_selection.py's planar search, smaller: 0.2 s is the largest workable T.
SEARCH = Workable(probe_episodes=400, check_every=100, check_episodes=50, confirm_episodes=0)


def planar(seed: int = 0) -> SDQL:
    return SDQL(
        PLANT,
        PlanarGoalTask(step=5.0, goal=(0.0, 0.0)),
        GRID,
        sample_times=(0.05, 0.1, 0.2),
        epsilon_sample_time=0.5,
        alpha=0.1,
        gamma=0.99,
        epsilon=0.1,
        seed=seed,
    )


def searching(seed: int = 0) -> SDQL:
    return SDQL(
        PLANT,
        PlanarGoalTask(step=5.0, goal=(0.0, 0.0), max_time=1.0),
        GRID,
        sample_times=(0.05, 0.1, 0.2, 0.5, 1.0),
        gamma=0.99,
        seed=seed,
        selection=SEARCH,
    )


def assert_same_state(a, b) -> None:
    left, right = a.state_arrays(), b.state_arrays()
    assert left.keys() == right.keys()
    for key in left:
        if key != "wall_time_s":
            assert np.array_equal(left[key], right[key]), key


def observers(tmp_path, name: str) -> list:
    return [
        EvalCallback(every=7, episodes=5),
        CheckpointCallback(every=9, folder=tmp_path / name),
        CSVLogger(tmp_path / f"{name}.csv"),
        lambda learner: None,
    ]


# ----------------------------------------------------------------- verbose, bar
def test_verbose_prints_one_line_per_chunk_and_quiet_prints_nothing(capsys):
    planar(1).learn(300, chunk=100)
    planar(1).learn(300, chunk=100, verbose=0)
    assert capsys.readouterr() == ("", "")
    planar(1).learn(300, chunk=100, verbose=1)
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert [line.split(": ")[1].split()[0] for line in lines] == ["100/300", "200/300", "300/300"]
    assert all(line.startswith("SDQL: ") and " episodes done, " in line for line in lines)
    assert all("episodes/s" in line and "ETA" in line and "best T = " in line for line in lines)


def test_verbose_follows_the_workable_search_and_says_why_it_ended_early(capsys):
    learner = searching().learn(5000, verbose=1)
    assert learner.search_finished_ and learner.episodes_ < 5000
    lines = capsys.readouterr().err.splitlines()
    assert all(line.startswith("SDQL: ") for line in lines)
    assert any("trying T = " in line and "last check = " in line for line in lines)
    assert "% success at " in lines[0]
    assert lines[-1] == (
        f"SDQL: the workable search has decided (T = 0.2 s) after "
        f"{learner.episodes_} episodes of 5,000"
    )


def test_the_bar_counts_the_episodes_asked_for_and_ends_where_the_search_did(capsys):
    planar(2).learn(400, progress_bar=True, chunk=100)
    err = capsys.readouterr().err
    assert "400/400" in err and "0/400" in err and "episode/s" in err
    learner = searching().learn(5000, progress_bar=True)
    done = learner.episodes_
    err = capsys.readouterr().err
    assert f"{done}/5000" in err
    # The bar's last frame: the search decided, so its count is its total.
    last = err.rstrip().split("\r")[-1]
    assert f"{done}/{done}" in last and "100%" in last


def test_a_stopping_callback_ends_the_bar_and_says_so(capsys):
    stop = StopTrainingOnSuccessThreshold(0.9, every=20, episodes=50)
    learner = planar(5).learn(5000, callback=stop, progress_bar=True, verbose=1)
    assert learner.episodes_ == 40
    err = capsys.readouterr().err
    assert "40/40" in err
    assert "SDQL: a callback stopped learning after 40 episodes of 5,000" in err
    assert "SDQL: 40/5000 episodes done" in err  # the verbose line, above the bar


def test_bad_feedback_arguments_are_refused_in_one_line():
    learner = planar()
    with pytest.raises(ValueError, match=r"^verbose must be an integer >= 0, got -1$"):
        learner.learn(10, verbose=-1)
    with pytest.raises(ValueError, match=r"^progress_bar must be True or False, got 'yes'$"):
        learner.learn(10, progress_bar="yes")  # type: ignore[arg-type]
    assert learner.episodes_ == 0


# ------------------------------------------------------------------ determinism
def test_feedback_and_observers_leave_the_table_learners_unchanged(tmp_path, capsys):
    plain = planar(3).learn(60, chunk=10)
    watched = planar(3).learn(
        60, chunk=10, callback=observers(tmp_path, "sdql"), progress_bar=True, verbose=1
    )
    assert_same_state(plain, watched)
    plain = searching(4).learn(800)
    watched = searching(4).learn(
        800, callback=observers(tmp_path, "search"), progress_bar=True, verbose=1
    )
    assert_same_state(plain, watched)
    grid = QGrid((-50.0, -0.21, -0.35), (50.0, 0.21, 0.35), (5, 9, 9))
    plain_gym = GymSDQL(gym.make("sdql/CartPole-v0"), grid, seed=5).learn(20)
    watched_gym = GymSDQL(gym.make("sdql/CartPole-v0"), grid, seed=5).learn(
        20, callback=observers(tmp_path, "gym"), chunk=4, progress_bar=True, verbose=1
    )
    assert_same_state(plain_gym, watched_gym)
    capsys.readouterr()


def test_feedback_and_observers_leave_the_network_learner_unchanged(tmp_path, capsys):
    pytest.importorskip("torch")
    from sdql.experiments import config as cfg

    small = [*SMALL_VALUE, "run.seed=3"]
    plain = cfg.build_learner(cfg.load("cartpole-v1-network", small)).learn(20)
    evaluation = EvalCallback(every=10, episodes=5)
    watched = cfg.build_learner(cfg.load("cartpole-v1-network", small)).learn(
        20, callback=[evaluation, CSVLogger(tmp_path / "n.csv")], verbose=1, progress_bar=True
    )
    assert_same_state(plain, watched)
    assert [r.episodes for r in evaluation.records_] == [10, 20]
    assert "NetworkSDQL: 20/20 episodes done" in capsys.readouterr().err


# ------------------------------------------------------------------ the loggers
def test_the_csv_logger_appends_a_row_per_chunk(tmp_path):
    path = tmp_path / "logs" / "planar.csv"
    learner = planar(6).learn(250, callback=CSVLogger(path), chunk=100)
    learner.learn(100, callback=CSVLogger(path), chunk=100)  # a second call appends
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    assert list(rows[0]) == list(logs.COLUMNS)
    assert [int(r["episodes"]) for r in rows] == [100, 200, 250, 350]
    assert int(rows[-1]["decisions"]) == learner.decisions_
    assert float(rows[-1]["wall_time_s"]) == learner.wall_time_s_
    assert float(rows[-1]["sample_time"]) == learner.best_sample_time_
    assert all(r["searching"] == "0" and r["check_success"] == "" for r in rows)
    path = tmp_path / "search.csv"
    learner = searching().learn(5000, callback=CSVLogger(path))
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    assert rows[0]["searching"] == "1" and rows[-1]["searching"] == "0"
    assert float(rows[-1]["sample_time"]) == learner.best_sample_time_ == 0.2
    assert all(0.0 <= float(r["check_success"]) <= 1.0 for r in rows)
    assert int(rows[-1]["episodes"]) == learner.episodes_


def test_tensorboard_is_refused_in_one_line_naming_its_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    with pytest.raises(ImportError) as error:
        logs.TensorBoardLogger("tb")
    message = str(error.value)
    assert "\n" not in message and "pip install 'sdql[tensorboard]'" in message


def test_tensorboard_writes_the_figures_through_a_summary_writer(monkeypatch, tmp_path):
    scalars: list[tuple[str, float, int]] = []

    class SummaryWriter:
        def __init__(self, log_dir):
            self.log_dir = log_dir

        def add_scalar(self, tag, value, step):
            scalars.append((tag, value, step))

        def flush(self):
            pass

        def close(self):
            scalars.append(("closed", 0.0, 0))

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)
    monkeypatch.setitem(
        sys.modules, "tensorboardX", types.SimpleNamespace(SummaryWriter=SummaryWriter)
    )
    planar(7).learn(200, callback=logs.TensorBoardLogger(tmp_path / "tb"), chunk=100)
    steps = sorted({step for tag, _, step in scalars if tag == "sdql/decisions"})
    assert steps == [100, 200]
    # No search: no check to write; the writer closed when learning ended.
    tags = {"sdql/decisions", "sdql/wall_time_s", "sdql/sample_time", "sdql/searching"}
    assert {tag for tag, _, _ in scalars} == {*tags, "closed"}


# --------------------------------------------------------- the runner's messages
def test_the_runners_messages_are_log_records_the_library_does_not_print(capsys, caplog):
    assert logging.getLogger("sdql").handlers == []
    with caplog.at_level(logging.INFO, logger="sdql"):
        bar = _Progress("lines", "pendulum-constant", 10, 0)
        bar.compiling()
        bar.compiled(2.0, {"hits": 0, "misses": 2})
        bar.reporter.update(10, 10, status={"best T": "0.05 s"})
    assert capsys.readouterr() == ("", "")
    assert {r.name for r in caplog.records} == {"sdql.experiments.runner"}
    assert [r.getMessage() for r in caplog.records][:2] == [
        "pendulum-constant: compiling or loading the training loop...",
        "pendulum-constant: the training loop was compiled in 2.0 s",
    ]
    assert caplog.records[2].getMessage().startswith("pendulum-constant: 10/10 episodes done")


def test_the_command_line_prints_the_runners_messages_as_before(capsys):
    with logs.echo_to_stderr():
        bar = _Progress("lines", "pendulum-constant", 10, 0)
        bar.compiling()
        bar.compiled(2.0, {"hits": 0, "misses": 2})
        bar.reporter.update(10, 10, status={"best T": "0.05 s"})
        gym_bar = _Progress("lines", "cartpole-v1", 10, 0)
        gym_bar.compiling(python_stepped=True)
        gym_bar.compiled(0.0, {"hits": 1, "misses": 0})
        stopped = _Progress("lines", "robot", 10, 0)
        stopped.compiling()
        stopped.close()  # the compile failed: its line ends, nothing more
    lines = capsys.readouterr().err.split("\n")
    assert (
        lines[0] == "pendulum-constant: compiling or loading the training loop... compiled in 2.0 s"
    )
    assert lines[1].startswith("pendulum-constant: 10/10 episodes done, ")
    assert lines[2] == (
        "cartpole-v1: the environment steps in Python (Gymnasium); its update kernels "
        "loaded from the cache"
    )
    assert lines[3:] == ["robot: compiling or loading the training loop...", ""]
    assert logging.getLogger("sdql").handlers == []
    assert logging.getLogger("sdql").level == logging.NOTSET
