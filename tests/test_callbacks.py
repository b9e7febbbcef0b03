"""The callbacks of ``learn`` (``sdql.learn.callbacks``).

Covers: EvalCallback evaluates at every multiple of ``every`` (chunks end there, also
across ``learn`` calls), from its own seed stream (same seed, same records; the
records are the rollouts of that stream), keeps the best state in memory or on disk
and puts it back; CheckpointCallback writes a loadable checkpoint per multiple;
StopTrainingOnSuccessThreshold stops learning early; CallbackList and a plain list
call every callback and stop on any False; a plain callable still works; and what is
not a callback, or a bad setting, is refused in one line before anything is learned.
"""

from __future__ import annotations

import numpy as np
import pytest

from sdql.learn import (
    SDQL,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    QGrid,
    StopTrainingOnSuccessThreshold,
    streams,
)
from sdql.systems import PlanarRobotParams
from sdql.tasks import PlanarGoalTask

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

# The planar robot of tests/test_learn.py: one compiled pair, learned in milliseconds,
# greedy success near 100% after a few hundred episodes.
PLANT = PlanarRobotParams(tau=0.01)
TASK = PlanarGoalTask(step=5.0, goal=(0.0, 0.0))
GRID = QGrid((-10.0, -10.0), (10.0, 10.0), (5, 5))


def planar(seed: int = 0) -> SDQL:
    return SDQL(
        PLANT,
        TASK,
        GRID,
        sample_times=(0.05, 0.1, 0.2),
        epsilon_sample_time=0.5,
        alpha=0.1,
        gamma=0.99,
        epsilon=0.1,
        seed=seed,
    )


def learned(learner: SDQL) -> dict[str, np.ndarray]:
    return {k: v for k, v in learner.state_arrays().items() if k != "wall_time_s"}


def assert_same_state(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


# ----------------------------------------------------------------- EvalCallback
def test_eval_callback_evaluates_at_every_multiple_from_its_own_stream():
    seen = []
    evaluation = EvalCallback(every=150, episodes=20)
    learner = planar(1).learn(
        600, callback=[evaluation, lambda lr: seen.append(lr.episodes_)], chunk=100
    )
    # Chunks of at most 100 episodes end at the multiples of 150 too.
    assert [r.episodes for r in evaluation.records_] == [150, 300, 450, 600]
    assert seen == [100, 150, 250, 300, 400, 450, 550, 600]
    assert all(r.rollouts == 20 and 0.0 <= r.success_rate <= 1.0 for r in evaluation.records_)
    # The last record is the greedy rollouts of the callbacks' stream, child 600.
    last = evaluation.records_[-1]
    stream = np.random.SeedSequence(1, spawn_key=(streams.CALLBACKS.number, 600))
    rollouts = learner.greedy_rollouts(learner.sample_time_index(None), 20, stream)
    assert last.success_rate == rollouts.successes.mean()
    assert last.mean_return == rollouts.returns.mean()
    assert last.sample_time == learner.best_sample_time_


def test_eval_callback_records_are_the_same_for_the_same_seed_and_across_calls():
    whole, again, split = (EvalCallback(every=100, episodes=30) for _ in range(3))
    planar(2).learn(400, callback=whole)
    planar(2).learn(400, callback=again)
    resumed = planar(2).learn(130, callback=split)
    resumed.learn(270, callback=split)  # evaluates at 200, 300, 400 as one call does
    assert whole.records_ == again.records_ == split.records_
    other = EvalCallback(every=100, episodes=30, seed=7)
    planar(2).learn(400, callback=other)
    assert [r.episodes for r in other.records_] == [100, 200, 300, 400]
    seeded = EvalCallback(every=100, episodes=30, seed=7)
    planar(2).learn(400, callback=seeded)
    assert seeded.records_ == other.records_


def test_eval_callback_keeps_the_best_state_and_puts_it_back(tmp_path):
    in_memory = EvalCallback(every=50, episodes=30)
    on_disk = EvalCallback(every=50, episodes=30, best_path=tmp_path / "best" / "best.npz")
    learner = planar(3).learn(300, callback=[in_memory, on_disk])
    best = in_memory.best_
    assert best is not None and best == on_disk.best_
    ranked = max(in_memory.records_, key=lambda r: (r.success_rate, r.mean_return))
    assert (best.success_rate, best.mean_return) == (ranked.success_rate, ranked.mean_return)
    assert best == next(r for r in in_memory.records_ if r == ranked)  # the first of equals
    # The state kept is the learner's at that evaluation, as a fresh run to it learns it.
    at_best = learned(planar(3).learn(best.episodes))
    assert in_memory.best_state_ is not None
    kept = {k: v for k, v in in_memory.best_state_.items() if k != "wall_time_s"}
    assert_same_state(kept, at_best)
    assert not (tmp_path / "best" / "best.npz").is_dir()
    assert_same_state(learned(SDQL.load(tmp_path / "best" / "best.npz")), at_best)
    assert_same_state(learned(in_memory.restore_best(planar(3))), at_best)
    assert_same_state(learned(on_disk.restore_best(learner)), at_best)
    with pytest.raises(ValueError, match="kept no best state"):
        EvalCallback(every=50).restore_best(learner)


# ----------------------------------------------------------- CheckpointCallback
def test_checkpoint_callback_saves_every_multiple(tmp_path):
    checkpoints = CheckpointCallback(every=100, folder=tmp_path / "ck", prefix="planar")
    planar(4).learn(250, callback=checkpoints, chunk=70)
    names = [p.name for p in checkpoints.paths_]
    assert names == ["planar_100_episodes.npz", "planar_200_episodes.npz"]
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == names
    assert_same_state(learned(SDQL.load(checkpoints.paths_[1])), learned(planar(4).learn(200)))


# ------------------------------------------------ StopTrainingOnSuccessThreshold
def test_stop_training_on_success_threshold_stops_early():
    # Seed 5's greedy success at its best T, every 20 episodes: 66%, then 94% at 40.
    stop = StopTrainingOnSuccessThreshold(0.9, every=20, episodes=50)
    learner = planar(5).learn(5000, callback=stop)
    assert learner.episodes_ == stop.stopped_at_ == 40 < 5000
    assert [r.success_rate for r in stop.records_] == [0.66, 0.94]
    assert all(len(v) == 40 for v in learner.curves_.values())
    assert stop.best_state_ is None  # it only evaluates unless asked to keep
    # At T = 0.05 s the same seed reaches at most 94% in 200 episodes: no stop.
    never = StopTrainingOnSuccessThreshold(0.95, every=20, episodes=50, sample_time=0.05)
    learner = planar(5).learn(200, callback=never)
    assert learner.episodes_ == 200 and never.stopped_at_ is None
    assert len(never.records_) == 10
    assert max(r.success_rate for r in never.records_) == 0.94
    assert all(r.sample_time == 0.05 for r in never.records_)


# ------------------------------------------------------------------ lists
def test_callback_list_calls_every_callback_and_stops_on_any_false():
    calls: list[tuple[str, int]] = []

    def stopper(learner):
        calls.append(("stopper", learner.episodes_))
        return learner.episodes_ < 100

    def watcher(learner):
        calls.append(("watcher", learner.episodes_))

    learner = planar(6).learn(500, callback=CallbackList([stopper, watcher]), chunk=50)
    assert learner.episodes_ == 100
    assert calls == [("stopper", 50), ("watcher", 50), ("stopper", 100), ("watcher", 100)]
    # A plain list is a CallbackList.
    calls.clear()
    planar(6).learn(500, callback=[stopper, watcher], chunk=50)
    assert calls[-2:] == [("stopper", 100), ("watcher", 100)]


@pytest.mark.parametrize(
    ("callback", "words"),
    [
        (3, "callback must be a callable, a list of callables or None, got 3"),
        ([print, "x"], "callback[1] must be callable, got 'x'"),
        ("stop", "callback must be a callable"),
    ],
)
def test_what_is_not_a_callback_is_refused_before_learning(callback, words):
    learner = planar(7)
    with pytest.raises(ValueError, match=r"^" + words.replace("[", r"\[").replace("]", r"\]")):
        learner.learn(50, callback=callback)
    assert learner.episodes_ == 0


def test_bad_callback_settings_are_one_line():
    for make, words in [
        (lambda: EvalCallback(every=0), "every must be an integer >= 1, got 0"),
        (lambda: EvalCallback(episodes=-1), "episodes must be an integer >= 1, got -1"),
        (lambda: StopTrainingOnSuccessThreshold(0.0), "threshold must be in (0, 1], got 0.0"),
        (lambda: StopTrainingOnSuccessThreshold(1.5), "threshold must be in (0, 1], got 1.5"),
        (lambda: CheckpointCallback(0, "x"), "every must be an integer >= 1, got 0"),
    ]:
        with pytest.raises(ValueError) as error:
            make()
        assert str(error.value) == words
    # A sample time that is not a candidate is refused at the start, nothing learned.
    learner = planar(7)
    with pytest.raises(ValueError, match="sample_time must be one of the candidates"):
        learner.learn(50, callback=EvalCallback(every=10, sample_time=0.3))
    assert learner.episodes_ == 0
    assert all(len(v) == 0 for v in learner.curves_.values())
