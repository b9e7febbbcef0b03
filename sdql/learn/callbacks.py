"""Callbacks of ``learn``: greedy evaluation, checkpoints, early stopping, and their driver.

``learner.learn(episodes, callback=...)`` takes a callable ``callback(learner) -> bool |
None``, called after every chunk of episodes (``False`` stops learning), a list of
callables, or one of the classes here, Stable-Baselines3's callbacks in this learner's
terms:

* :class:`EvalCallback`: a greedy evaluation every ``every`` episodes, each recorded;
  keeps the best learner state (in memory, or saved to a path).
* :class:`CheckpointCallback`: ``learner.save`` every ``every`` episodes into a folder.
* :class:`StopTrainingOnSuccessThreshold`: a greedy evaluation every ``every`` episodes
  that stops learning once its success rate reaches a threshold.
* :class:`CallbackList`: several, called in order; learning stops if any says so.
* :class:`sdql.logs.CSVLogger`: one row per chunk (episodes, decisions, T, ...);
  :class:`sdql.logs.TensorBoardLogger` the same as scalars (the ``tensorboard`` extra).

The protocol is small, so anything callable takes part: an object may also have
``on_training_start(learner, episodes)`` and ``on_training_end(learner)``, called at the
start and the end of every ``learn`` call, and ``due(episodes) -> int | None``, the
episode count at which it wants to be called next. ``learn`` ends its chunks there, so
a callback with ``every`` runs at every multiple of ``every`` episodes exactly, counted
over the learner's whole life (a resumed run evaluates where an uninterrupted one
does). That changes nothing learned: the loop keeps its state in arrays, and the
result does not depend on where chunks end.

Determinism: an evaluation draws its rollouts from its own stream,
:data:`sdql.learn.streams.CALLBACKS` of the learner's seed (or the callback's own
``seed``), child ``e`` for the evaluation after episode ``e``; the same seed gives the
same records, and evaluating never moves the training's draws, so a callback that only
observes leaves everything learned bit for bit as without it.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io, _validate, progress
from sdql.learn import streams
from sdql.learn.records import FIXED

#: What ``learn`` takes as its ``callback``: one callable, a list of them, or None.
CallbackLike = Callable[[Any], bool | None] | Sequence[Callable[[Any], bool | None]] | None


# --------------------------------------------------------------------- the status
@dataclasses.dataclass(frozen=True)
class TrainingStatus:
    """Where a learner's training stands, as the verbose lines and the loggers show it.

    Attributes
    ----------
    episodes, decisions : int
        Learned so far.
    wall_time_s : float
        Seconds spent learning (``wall_time_s_``: the compile and the callbacks aside).
    sample_time : float
        T in s trained now: the candidate the workable search is probing; else the best
        T (argmax V_T), or the primitive step of a hold chosen per state.
    searching : bool
        Whether a workable search is still running.
    checked_sample_time : float or None
        T in s of the search's last check (None before any, and without a search).
    check_success : float or None
        That candidate's measured greedy success (its confirmation's, else its
        screening's, as ``summary.json`` reports it).
    """

    episodes: int
    decisions: int
    wall_time_s: float
    sample_time: float
    searching: bool
    checked_sample_time: float | None
    check_success: float | None


def training_status(learner: Any) -> TrainingStatus:
    """The :class:`TrainingStatus` of ``learner`` now."""
    search = learner.search_
    checked = success = None
    searching = search is not None and not search.finished
    if search is not None:
        done = np.flatnonzero(search.checks > 0)
        if done.size:  # the search checks in the order it tries candidates
            last = int(done[np.argmax(search.tried[done])])
            checked = float(learner.sample_times[last])
            success = search.candidate_record(learner, last)["success"]
    trained = learner.sample_times[search.current] if searching else learner.best_sample_time_
    return TrainingStatus(
        episodes=int(learner.episodes_),
        decisions=int(learner.decisions_),
        wall_time_s=float(learner.wall_time_s_),
        sample_time=float(trained),
        searching=searching,
        checked_sample_time=checked,
        check_success=None if success is None else float(success),
    )


def status_words(learner: Any) -> dict[str, str]:
    """The figures a progress line or bar shows beside the counts (``key = value``)."""
    status = training_status(learner)
    if status.searching:
        words = {"trying T": f"{status.sample_time:g} s"}
    elif learner.search_ is not None:
        words = {"workable T": f"{status.sample_time:g} s"}
    elif learner.hold_rule != FIXED:  # a hold chosen per state has no one T
        words = {"primitive step": f"{status.sample_time:g} s"}
    else:
        words = {"best T": f"{status.sample_time:g} s"}
    if status.check_success is not None:
        words["last check"] = (
            f"{progress.percent(status.check_success)} success at {status.checked_sample_time:g} s"
        )
    return words


# ---------------------------------------------------------------- the protocol
class BaseCallback:
    """A callback of ``learn`` that runs :meth:`on_due` every ``every`` episodes.

    A subclass writes :meth:`on_due`; returning ``False`` stops learning.

    Parameters
    ----------
    every : int or None
        Episodes between two calls of :meth:`on_due`, at multiples of ``every`` of the
        learner's episode count; ``None`` after every chunk.
    """

    def __init__(self, every: int | None = None) -> None:
        self.every = None if every is None else _validate.positive_int("every", every)
        self._last: int | None = None

    def on_training_start(self, learner: Any, episodes: int) -> None:
        """Called when ``learn(episodes)`` starts, before its first episode."""
        self._last = int(learner.episodes_)

    def on_training_end(self, learner: Any) -> None:
        """Called when ``learn`` ends, however it ends."""

    def due(self, episodes: int) -> int | None:
        """The episode count at which this callback wants to run next (None: any)."""
        return None if self.every is None else (episodes // self.every + 1) * self.every

    def __call__(self, learner: Any) -> bool | None:
        done = int(learner.episodes_)
        last = 0 if self._last is None else self._last
        if self.every is not None and done // self.every <= last // self.every:
            return None
        self._last = done
        return self.on_due(learner)

    def on_due(self, learner: Any) -> bool | None:
        raise NotImplementedError


class CallbackList(BaseCallback):
    """Several callbacks, called in order after every chunk; learning stops if any of
    them returns ``False`` (every one is still called, so a logger sees the last chunk)."""

    def __init__(self, callbacks: Sequence[Callable[[Any], bool | None]]) -> None:
        super().__init__()
        self.callbacks = list(callbacks)
        for i, callback in enumerate(self.callbacks):
            if not callable(callback):
                raise ValueError(f"callback[{i}] must be callable, got {callback!r}")

    def on_training_start(self, learner: Any, episodes: int) -> None:
        for callback in self.callbacks:
            start = getattr(callback, "on_training_start", None)
            if start is not None:
                start(learner, episodes)

    def on_training_end(self, learner: Any) -> None:
        for callback in self.callbacks:
            end = getattr(callback, "on_training_end", None)
            if end is not None:
                end(learner)

    def due(self, episodes: int) -> int | None:
        wanted = [getattr(c, "due", lambda _: None)(episodes) for c in self.callbacks]
        known = [int(w) for w in wanted if w is not None]
        return min(known) if known else None

    def __call__(self, learner: Any) -> bool | None:
        results = [callback(learner) for callback in self.callbacks]
        return False if any(r is False for r in results) else None


def as_callback(callback: CallbackLike) -> CallbackList | None:
    """``learn``'s ``callback`` argument as one :class:`CallbackList` (None for None)."""
    if callback is None:
        return None
    if isinstance(callback, CallbackList):
        return callback
    if callable(callback):
        return CallbackList([callback])
    if isinstance(callback, list | tuple):
        return CallbackList(callback)
    raise ValueError(f"callback must be a callable, a list of callables or None, got {callback!r}")


# ----------------------------------------------------------------- evaluation
@dataclasses.dataclass(frozen=True)
class EvalRecord:
    """One greedy evaluation of an :class:`EvalCallback`.

    Attributes
    ----------
    episodes, decisions : int
        The learner's training episodes and decisions when it was evaluated.
    sample_time : float
        T in s of the policy evaluated (and of the plant's sampling).
    success_rate : float
        Fraction of the rollouts that succeeded.
    mean_return : float
        Mean total shaped reward of a rollout.
    rollouts : int
        Greedy rollouts run.
    """

    episodes: int
    decisions: int
    sample_time: float
    success_rate: float
    mean_return: float
    rollouts: int


class EvalCallback(BaseCallback):
    """A greedy evaluation every ``every`` episodes; records each and keeps the best state.

    Parameters
    ----------
    every : int
        Training episodes between two evaluations (at multiples of ``every``).
    episodes : int
        Greedy rollouts (ε = 0, no learning) per evaluation.
    sample_time : float or None
        The candidate T whose policy is evaluated; the learner's best T by default.
    seed : int or None
        Seed of the evaluations: the one after episode e draws from
        ``SeedSequence(seed, spawn_key=(e,))``; by default the learner's own stream
        :data:`sdql.learn.streams.CALLBACKS`, independent of training and of
        ``evaluate``.
    best_path : str, Path or None
        Where to save the best learner (``learner.save``, a ``.npz``); ``None`` keeps a
        copy of its learned arrays in memory instead (``best_state_``).
    keep_best : bool
        Keep the best state at all (``False``: only record).
    verbose : int
        1: one line on stderr per evaluation.

    Attributes
    ----------
    records_ : list of EvalRecord
        Every evaluation, in order.
    best_ : EvalRecord or None
        The best evaluation: the highest success rate, ties broken by the mean return
        (the earlier one among equals).
    best_state_ : dict of numpy.ndarray or None
        ``learner.state_arrays()`` copied at the best evaluation (``best_path`` None).
        :meth:`restore_best` puts it back.
    """

    def __init__(
        self,
        every: int = 1000,
        episodes: int = 100,
        sample_time: float | None = None,
        seed: int | None = None,
        best_path: str | Path | None = None,
        keep_best: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(_validate.positive_int("every", every))
        self.episodes = _validate.positive_int("episodes", episodes)
        self.sample_time = sample_time
        self.seed = None if seed is None else _validate.positive_int("seed", seed, minimum=0)
        self.best_path = None if best_path is None else Path(best_path)
        self.keep_best = bool(keep_best)
        self.verbose = _validate.positive_int("verbose", verbose, minimum=0)
        self.records_: list[EvalRecord] = []
        self.best_: EvalRecord | None = None
        self.best_state_: dict[str, np.ndarray] | None = None

    def on_training_start(self, learner: Any, episodes: int) -> None:
        super().on_training_start(learner, episodes)
        learner.sample_time_index(self.sample_time)  # a candidate, or one line now

    def stream(self, learner: Any) -> np.random.SeedSequence:
        """The seed sequence of the evaluation at the learner's episode count now."""
        episode = int(learner.episodes_)
        if self.seed is None:
            return np.random.SeedSequence(
                learner.seed, spawn_key=(streams.CALLBACKS.number, episode)
            )
        return np.random.SeedSequence(self.seed, spawn_key=(episode,))

    def evaluate(self, learner: Any) -> EvalRecord:
        """Evaluate ``learner`` greedily now, record it and keep it if it is the best."""
        i_t = learner.sample_time_index(self.sample_time)
        result = learner.greedy_rollouts(i_t, self.episodes, self.stream(learner))
        record = EvalRecord(
            episodes=int(learner.episodes_),
            decisions=int(learner.decisions_),
            sample_time=float(learner.sample_times[i_t]),
            success_rate=float(np.mean(result.successes)),
            mean_return=float(np.mean(result.returns)),
            rollouts=self.episodes,
        )
        self.records_.append(record)
        best = self.best_
        better = best is None or (record.success_rate, record.mean_return) > (
            best.success_rate,
            best.mean_return,
        )
        if better:
            self.best_ = record
            if self.keep_best:
                self._keep(learner)
        if self.verbose:
            print(
                f"{type(self).__name__}: episode {record.episodes:,}: greedy success "
                f"{progress.percent(record.success_rate)} of {record.rollouts:,} rollouts at "
                f"T = {record.sample_time:g} s, mean return {record.mean_return:.4g}"
                f"{', a new best' if better else ''}",
                file=sys.stderr,
                flush=True,
            )
        return record

    def _keep(self, learner: Any) -> None:
        if self.best_path is not None:
            _io.make_folder(self.best_path.parent)
            learner.save(self.best_path)
        else:
            self.best_state_ = {
                k: np.array(v, copy=True) for k, v in learner.state_arrays().items()
            }

    def on_due(self, learner: Any) -> bool | None:
        self.evaluate(learner)
        return None

    def restore_best(self, learner: Any) -> Any:
        """Put the best state kept back into ``learner`` (the one trained); returns it."""
        if self.best_ is None or not self.keep_best:
            raise ValueError(f"{type(self).__name__} has kept no best state to restore")
        if self.best_path is not None:
            from sdql.learn.checkpoint import read

            arrays, _meta = read(self.best_path)
        else:
            assert self.best_state_ is not None
            arrays = self.best_state_
        learner.set_state_arrays(arrays)
        return learner


class StopTrainingOnSuccessThreshold(EvalCallback):
    """A greedy evaluation every ``every`` episodes that stops learning once its success
    rate reaches ``threshold``.

    Parameters
    ----------
    threshold : float
        The success rate in (0, 1] at which learning stops.
    every, episodes, sample_time, seed, best_path, keep_best, verbose
        As for :class:`EvalCallback` (``keep_best`` is False by default here).

    Attributes
    ----------
    stopped_at_ : int or None
        The episode count at which it stopped learning (None while it has not).
    records_, best_, best_state_
        As for :class:`EvalCallback`.
    """

    def __init__(
        self,
        threshold: float,
        every: int = 1000,
        episodes: int = 100,
        sample_time: float | None = None,
        seed: int | None = None,
        best_path: str | Path | None = None,
        keep_best: bool = False,
        verbose: int = 0,
    ) -> None:
        super().__init__(every, episodes, sample_time, seed, best_path, keep_best, verbose)
        self.threshold = _validate.in_range("threshold", threshold, 0.0, 1.0, low_open=True)
        self.stopped_at_: int | None = None

    def on_due(self, learner: Any) -> bool | None:
        record = self.evaluate(learner)
        if record.success_rate < self.threshold:
            return None
        self.stopped_at_ = record.episodes
        if self.verbose:
            print(
                f"{type(self).__name__}: stopping at episode {record.episodes:,}: "
                f"{progress.percent(record.success_rate)} >= "
                f"{progress.percent(self.threshold)}",
                file=sys.stderr,
                flush=True,
            )
        return False


# ----------------------------------------------------------------- checkpoints
class CheckpointCallback(BaseCallback):
    """``learner.save`` every ``every`` episodes, to ``folder/{prefix}_{episodes}_episodes.npz``.

    Each file is written atomically and loads with ``type(learner).load(path)``.

    Attributes
    ----------
    paths_ : list of Path
        The checkpoints written, in order.
    """

    def __init__(self, every: int, folder: str | Path, prefix: str = "checkpoint") -> None:
        super().__init__(_validate.positive_int("every", every))
        self.folder = Path(folder)
        if not prefix or "/" in prefix:
            raise ValueError(f"prefix must be a non-empty file name part, got {prefix!r}")
        self.prefix = prefix
        self.paths_: list[Path] = []

    def on_due(self, learner: Any) -> bool | None:
        _io.make_folder(self.folder)
        path = self.folder / f"{self.prefix}_{int(learner.episodes_)}_episodes.npz"
        learner.save(path)
        self.paths_.append(path)
        return None


# ------------------------------------------------------------------ the driver
class Training:
    """What one ``learn`` call does besides learning: its callbacks, bar and lines.

    ``learn`` makes it first (its arguments are checked before any work), calls
    :meth:`start` once the loop is compiled, :meth:`chunk` for the size of each chunk,
    :meth:`after_chunk` after each (False: stop), :meth:`end` when the loop ends
    normally and :meth:`close` however it ends. It only observes: the learner's state
    is the same with it as without.
    """

    def __init__(self, callback: CallbackLike, progress_bar: bool, verbose: int) -> None:
        self.hooks = as_callback(callback)
        if not isinstance(progress_bar, bool):
            raise ValueError(f"progress_bar must be True or False, got {progress_bar!r}")
        self.verbose = _validate.positive_int("verbose", verbose, minimum=0)
        self.progress_bar = progress_bar
        self.reporter: progress.Reporter | None = None
        self.stopped = False
        self.first = 0
        self.episodes = 0

    def start(self, learner: Any, episodes: int) -> None:
        self.first, self.episodes = int(learner.episodes_), episodes
        mode = "bar" if self.progress_bar else "lines" if self.verbose else None
        if mode is not None and episodes > 0:
            self.reporter = progress.Reporter(type(learner).__name__, "episode", mode, rate=True)
            # A new stage: the rate and the ETA count training from here, compiled.
            self.reporter.update(0, episodes, line=False)
        if self.hooks is not None:
            self.hooks.on_training_start(learner, episodes)

    def chunk(self, done: int, chunk: int) -> int:
        """Episodes in the next chunk from ``done``: ``chunk``, or fewer to end where a
        callback wants to run."""
        due = None if self.hooks is None else self.hooks.due(done)
        return chunk if due is None else max(1, min(chunk, due - done))

    def after_chunk(self, learner: Any) -> bool:
        """Report the chunk and call the callbacks; False when one stops learning."""
        if self.reporter is not None:
            words = status_words(learner)
            self.reporter.update(learner.episodes_ - self.first, self.episodes, status=words)
            if self.reporter.mode == "bar" and self.verbose:
                self.reporter.say(words)
        if self.hooks is not None and self.hooks(learner) is False:
            self.stopped = True
        return not self.stopped

    def end(self, learner: Any) -> None:
        """The loop ended normally: a bar that stopped short ends at its final count,
        and a verbose run says why it stopped short."""
        reporter = self.reporter
        done = int(learner.episodes_) - self.first
        if reporter is None or done >= self.episodes:
            return
        reporter.finish()
        if not self.verbose:
            return
        of = f"{progress.plural(done, 'episode')} of {self.episodes:,}"
        if self.stopped:
            reporter.note(f"a callback stopped learning after {of}")
        elif learner.search_finished_:
            reporter.note(
                f"the workable search has decided (T = {learner.best_sample_time_:g} s) after {of}"
            )

    def close(self, learner: Any) -> None:
        if self.reporter is not None:
            self.reporter.close()
        if self.hooks is not None:
            self.hooks.on_training_end(learner)
