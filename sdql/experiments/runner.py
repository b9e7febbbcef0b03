"""Turn a resolved config into a run folder, with checkpoints that make runs resumable.

A run folder holds ``config.toml`` (fully resolved), ``checkpoint.npz`` (everything
learned, the generator state and the episode count), ``curves.csv`` and
``summary.json``. Every file is written atomically, a checkpoint every
``run.checkpoint_every`` episodes and at the end, so a run killed at any moment and
resumed with ``resume=True`` ends bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io, compiled, interrupts, progress
from sdql._io import parse_text, read_toml_file
from sdql._version import __version__
from sdql.errors import ConfigError, Interrupted, WriteFailed
from sdql.experiments import toml_out
from sdql.experiments.config import build_learner, resolve, stated
from sdql.learn.base import SampledDataLearner
from sdql.learn.checkpoint import FORMAT_VERSION
from sdql.learn.checkpoint import read as read_checkpoint
from sdql.learn.records import FIXED, PLANT_STEPS
from sdql.learn.sdql import SDQL
from sdql.tasks.base import OUTCOME_NAMES

CONFIG_FILE = "config.toml"
CHECKPOINT_FILE = "checkpoint.npz"
CURVES_FILE = "curves.csv"
SUMMARY_FILE = "summary.json"
NOTHING_WRITTEN = "nothing was written"

#: The runner's messages (see :mod:`sdql.logs`): the library never prints them itself.
log = logging.getLogger(__name__)


def default_out(config: dict[str, Any]) -> Path:
    """``runs/<name>-seed<seed>``."""
    return Path("runs") / f"{config['name']}-seed{config['run']['seed']}"


def _comparable(config: dict[str, Any]) -> dict[str, Any]:
    # A resumed run may ask for more episodes; anything else must match the checkpoint.
    out = json.loads(json.dumps(config))
    out["learning"].pop("episodes", None)
    return out


def _is_temporary(path: Path) -> bool:
    # What a write killed midway leaves (see sdql._io): never part of a run.
    return path.name.startswith(".") and path.name.endswith(".tmp")


def check_out_dir(out: Path, resume: bool) -> None:
    """Refuse output paths that would lose or mix work, before anything is written."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder path")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"--out {out}: {parent} is a file; give a folder path")
    checkpoint = out / CHECKPOINT_FILE
    if checkpoint.exists() and not checkpoint.is_file():
        raise ConfigError(f"{checkpoint} is not a file; move it away or choose another folder")
    if resume:
        # A run killed before its first checkpoint holds only its config.toml: it resumes
        # from episode 0 (prepare still checks the config against the stored one).
        if not checkpoint.is_file() and not (out / CONFIG_FILE).is_file():
            raise ConfigError(f"--resume: {out} has no {CHECKPOINT_FILE} to resume from")
    elif out.is_dir() and any(not _is_temporary(p) for p in out.iterdir()):
        raise ConfigError(
            f"--out {out} already holds a run; pass --resume to continue it or choose another folder"
        )


def prepare(
    config: dict[str, Any], out: Path, resume: bool
) -> tuple[SampledDataLearner, dict[str, Any]]:
    """Validate ``out``; return the learner, restored from its checkpoint on resume, and
    the config with what it left to its environment stated (:func:`stated`)."""
    check_out_dir(out, resume)
    learner = build_learner(config)
    config = stated(config, learner)
    if resume:
        stored_path = out / CONFIG_FILE
        try:
            stored = resolve(parse_text(stored_path.read_text("utf-8"), str(stored_path)))
        except OSError as error:
            raise ConfigError(f"--resume: cannot read {stored_path} ({error})") from None
        diff = config_difference(stored, config)
        if diff is not None:
            raise ConfigError(
                f"--resume: the config differs from the checkpoint's at {diff}; "
                "resume with the same config (only learning.episodes may change)"
            )
        if (out / CHECKPOINT_FILE).is_file():  # else killed before its first checkpoint
            arrays, _meta = read_checkpoint(out / CHECKPOINT_FILE)
            try:
                learner.set_state_arrays(arrays)
            except (KeyError, ValueError) as error:
                raise ConfigError(
                    f"--resume: checkpoint {out / CHECKPOINT_FILE} does not fit ({error})"
                ) from None
            searching = learner.search_ is not None or learner.cost_search_ is not None
            if not searching and learner.episodes_ > config["learning"]["episodes"]:
                raise ConfigError(
                    f"learning.episodes must be >= the {learner.episodes_} episodes already run, "
                    f"got {config['learning']['episodes']}"
                )
    # Only once the run is accepted: a kill inside an atomic write can leave its
    # temporary file (the target itself is intact), and a refused run changes nothing.
    if out.is_dir():
        for stale in out.glob(".*.tmp"):
            stale.unlink(missing_ok=True)
    return learner, config


def config_difference(stored: dict[str, Any], config: dict[str, Any]) -> str | None:
    """Where ``config`` differs from a run's stored one (``learning.episodes`` aside), or None."""
    a, b = _comparable(stored), _comparable(config)
    return None if a == b else _first_difference(a, b)


def _first_difference(a: Any, b: Any, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return _first_difference(a.get(key), b.get(key), f"{path}.{key}" if path else key)
    return f"{path} ({a!r} in the checkpoint, {b!r} now)"


def save_checkpoint(learner: SampledDataLearner, out: Path) -> None:
    learner.save(out / CHECKPOINT_FILE)


def curves_csv(learner: SampledDataLearner) -> str:
    c = learner.curves_
    times = np.asarray(learner.sample_times)[np.asarray(c["sample_time_index"], dtype=np.intp)]
    buffer = io.StringIO()
    buffer.write("episode,sample_time,average_reward,steps,outcome\n")
    for i in range(learner.episodes_):
        buffer.write(
            f"{i},{float(times[i])!r},{float(c['average_reward'][i])!r},{c['steps'][i]},"
            f"{OUTCOME_NAMES[int(c['outcome'][i])]}\n"
        )
    return buffer.getvalue()


class _Progress:
    """How a run shows its progress: its messages go to :data:`log` (``INFO``), which
    the ``sdql`` command prints on stderr (:func:`sdql.logs.echo_to_stderr`); a bar is
    drawn on stderr (through :class:`sdql.progress.Reporter`).

    ``"bar"``: a progress bar on a terminal (episodes/s, current best T), started once
    the loop is compiled so its rate and ETA are the training's own; ``"lines"``: one
    message at every checkpoint, for logs; ``"off"``: nothing (sweeps). Either way one
    line first says how the compiled loop was had: compiled, or loaded from the cache
    (begun before the compile, so a log shows it is under way, and ended after: two
    records, see :mod:`sdql.logs`). A workable search has no total known in advance
    (it ends when it decides), so it counts episodes and shows the candidate being tried.
    """

    def __init__(self, mode: str, name: str, total: int | None, initial: int):
        self.name = name
        self.reporter = progress.Reporter(name, "episode", mode=mode, rate=True, write=log.info)
        self.total = total
        self.initial = initial
        self._open_line = False
        self.python_stepped = False

    @property
    def mode(self) -> str:
        return self.reporter.mode

    def compiling(self, python_stepped: bool = False) -> None:
        # A Python-stepped loop (Gymnasium) compiles no loop: it says so once it knows how
        # it had its small update kernels.
        self.python_stepped = python_stepped
        if self.mode != "off" and not python_stepped:
            log.info(
                "%s: compiling or loading the training loop...",
                self.name,
                extra={"sdql_open": True},
            )
            self._open_line = True

    def compiled(self, seconds: float, cache: dict[str, int]) -> None:
        if self.mode != "off":
            how = "compiled" if cache["misses"] else "loaded from the cache"
            if not cache["misses"] and not cache["hits"]:
                how = "already in memory"
            if self.python_stepped:
                kernels = "" if how == "already in memory" else f"; its update kernels {how}"
                log.info("%s: the environment steps in Python (Gymnasium)%s", self.name, kernels)
            else:
                log.info(
                    "%s: the training loop was %s in %.1f s",
                    self.name,
                    how,
                    seconds,
                    extra={"sdql_tail": f" {how} in {seconds:.1f} s"},
                )
            self._open_line = False
        self.reporter.update(self.initial, self.total, line=False)
        self.reporter.restart()

    def _where(self, learner: Any) -> dict[str, str]:
        search = learner.search_
        if search is not None and not search.finished:
            return {
                "trying T": f"{learner.sample_times[search.current]:g} s",
                "workable T": f"{learner.best_sample_time_:g} s",
            }
        costs = learner.cost_search_
        if costs is not None and not costs.finished:
            if costs.fixed_hold >= 0:  # after the costs: one candidate at every decision
                return {"trying the fixed hold": f"{learner.sample_times[costs.fixed_hold]:g} s"}
            return {"trying cost": f"{costs.cost:.3g}"}
        if learner.hold_rule != FIXED:  # no one T: the holds are chosen per state
            return {"primitive step": f"{learner.best_sample_time_:g} s"}
        return {"best T": f"{learner.best_sample_time_:g} s"}

    def update(self, learner: Any) -> None:
        if self.mode == "bar":
            self.reporter.update(learner.episodes_, self.total, status=self._where(learner))

    def checkpoint(self, learner: Any) -> None:
        if self.mode == "lines":
            self.reporter.update(learner.episodes_, self.total, status=self._where(learner))

    def close(self) -> None:
        if self._open_line:  # the compile failed or was interrupted: end its line
            log.info(
                "%s: compiling or loading the training loop did not finish",
                self.name,
                extra={"sdql_tail": ""},
            )
            self._open_line = False
        self.reporter.close()


#: Seconds of training per chunk the loop aims at: a signal waits about this long for
#: its checkpoint (see :mod:`sdql.interrupts`). A chunk costs 4-5 ms of calling into
#: the compiled loop (measured on this machine under load), about 1.5% of 0.3 s.
CHUNK_SECONDS = 0.3
#: Episodes in the first chunk, before the rate is known, and at most in one.
FIRST_CHUNK, MAX_CHUNK = 10, 10_000
#: Chunks per call of ``learn``: the rate is measured again (and the chunk resized)
#: after each call, so a run whose episodes grow longer keeps its chunks short.
CHUNKS_PER_CALL = 4


def train(
    config: dict[str, Any],
    out: Path,
    resume: bool = False,
    progress: bool | None = None,
    evaluate: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """Train a resolved config into ``out`` and return its summary.

    SIGINT and SIGTERM (under :func:`sdql.interrupts.handled`) end the current chunk,
    write a checkpoint and raise :class:`~sdql.errors.Interrupted`; a write the system
    refuses raises :class:`~sdql.errors.WriteFailed` saying what the folder still holds.
    """
    existed = out.is_dir()
    with contextlib.ExitStack() as stack:
        if existed:  # lock before ``prepare`` clears stale temporary files
            stack.enter_context(folder_lock(out))
        learner, config = prepare(config, out, resume)
        saved = learner.episodes_ if (out / CHECKPOINT_FILE).is_file() else None
        try:
            _io.make_folder(out)
            if not existed:
                stack.enter_context(folder_lock(out))
            return _train(learner, config, out, progress, evaluate, figures)
        except WriteFailed as error:
            if not existed:  # a run refused its very first file leaves no folder behind
                with contextlib.suppress(OSError):
                    out.rmdir()
            kept = _what_is_kept(out, saved)
            then = "run it again" if kept == NOTHING_WRITTEN else "resume with --resume"
            raise error.but(kept, then) from None
        except Interrupted as error:
            if error.episodes is not None:
                raise
            # Interrupted outside the loop (compiling, evaluating, writing the last
            # files): the checkpoint on disk is what a resume starts from.
            episodes = _checkpoint_episodes(out)
            fresh = episodes is None and not (out / CONFIG_FILE).is_file()
            raise Interrupted(
                error.signum, episodes, "nothing was written; run it again" if fresh else None
            ) from None


def _checkpoint_episodes(out: Path) -> int | None:
    """Episodes in the folder's checkpoint, or None (none, or unreadable)."""
    try:
        return int(read_checkpoint(out / CHECKPOINT_FILE)[0]["curve_steps"].shape[0])
    except (OSError, ValueError, KeyError):
        return None


def _what_is_kept(out: Path, saved: int | None) -> str:
    """What a run folder holds after a failed write, in words."""
    episodes = _checkpoint_episodes(out)
    if episodes is not None:
        return f"the last checkpoint, at episode {episodes}, is intact"
    if saved is not None:
        return f"the checkpoint at episode {saved} is intact"
    if (out / CONFIG_FILE).is_file():
        return "no checkpoint was written yet (a resume starts from episode 0)"
    return NOTHING_WRITTEN


def _chunk(rate: float | None, every: int, last: int) -> int:
    """Episodes per chunk: about :data:`CHUNK_SECONDS` at ``rate`` episodes/s, at most
    twice the ``last`` chunk (a rate measured on a few episodes may be far off)."""
    if rate is None:
        return min(every, FIRST_CHUNK)
    return max(1, min(every, MAX_CHUNK, 2 * last, int(rate * CHUNK_SECONDS)))


def _train(
    learner: SampledDataLearner,
    config: dict[str, Any],
    out: Path,
    progress: bool | None,
    evaluate: bool,
    figures: bool,
) -> dict[str, Any]:
    _io.atomic_write_text(out / CONFIG_FILE, toml_out.dumps(config))
    cache_before = compiled.cache_stats(learner.compiled_functions())
    if progress is None:
        mode = "bar" if sys.stderr.isatty() else "lines"
    else:
        mode = "bar" if progress else "off"
    total = config["learning"]["episodes"]
    bar = _Progress(
        mode,
        config["name"],
        None if learner.search_ is not None or learner.cost_search_ is not None else total,
        learner.episodes_,
    )
    from sdql.learn.gym_loop import GymSDQL

    try:
        bar.compiling(python_stepped=isinstance(learner, GymSDQL))
        began = time.perf_counter()
        learner.learn(0)  # compiles (or loads) the loop now, so the bar measures training only
        cache = compiled.cache_stats(learner.compiled_functions())
        bar.compiled(time.perf_counter() - began, {k: cache[k] - cache_before[k] for k in cache})
        _learn_to_the_end(learner, config, out, bar)
    finally:
        bar.close()
    if not (out / CHECKPOINT_FILE).exists():  # zero episodes left to run
        save_checkpoint(learner, out)
    if learner.record_curves:
        _io.atomic_write_text(out / CURVES_FILE, curves_csv(learner))
    summary = summarize(learner, config)
    if evaluate:
        summary["evaluation"] = evaluate_learner(learner, config)
    # How this process got its compiled loop: loaded from numba's disk cache (hits),
    # compiled (misses), or neither (already in memory, e.g. a forked worker).
    cache_after = compiled.cache_stats(learner.compiled_functions())
    summary["compile_cache"] = {k: cache_after[k] - cache_before[k] for k in cache_after}
    _io.atomic_write_json(out / SUMMARY_FILE, summary)
    if figures:
        save_figures(learner, out)
    return summary


def _learn_to_the_end(
    learner: SampledDataLearner, config: dict[str, Any], out: Path, bar: _Progress
) -> None:
    """Learn the episodes left, with a checkpoint every ``run.checkpoint_every``.

    A signal ends the chunk being learned (chunks last about :data:`CHUNK_SECONDS`),
    then a checkpoint is written and :class:`~sdql.errors.Interrupted` raised; the
    result does not depend on where the chunks end, so the resumed run is the same.
    """
    total = config["learning"]["episodes"]
    every = config["run"]["checkpoint_every"]
    rate: float | None = None
    chunk = FIRST_CHUNK

    def step(learned: Any) -> bool:
        bar.update(learned)
        return interrupts.requested() is None

    with interrupts.deferred():
        while (left := learner.episodes_left(total)) > 0:
            # Checkpoints fall on multiples of checkpoint_every, whatever the resume point.
            boundary = min((learner.episodes_ // every + 1) * every, learner.episodes_ + left)
            chunk = _chunk(rate, every, chunk)
            first, began = learner.episodes_, time.perf_counter()
            upto = min(boundary, first + CHUNKS_PER_CALL * chunk)
            learner.learn(upto - first, callback=step, chunk=chunk)
            seconds = time.perf_counter() - began
            if learner.episodes_ > first and seconds > 0:
                rate = (learner.episodes_ - first) / seconds
            signum = interrupts.requested()
            finished = learner.episodes_ >= boundary or learner.episodes_left(total) == 0
            if finished or signum is not None:
                save_checkpoint(learner, out)
            if signum is not None:
                raise Interrupted(signum, learner.episodes_)
            if finished:
                bar.checkpoint(learner)


@contextlib.contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on the run folder, so two processes never train into it.

    The lock is on the folder itself (``flock`` of its descriptor), so it leaves no file
    behind and dies with the process that holds it.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fd = os.open(out, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(
                f"{out} is being written by another sdql process; wait for it to end "
                "or choose another folder"
            ) from None
        yield
    finally:
        os.close(fd)


def wait_for_writers(folders: list[Path], timeout: float) -> None:
    """Wait, at most ``timeout`` s in all, until no process trains into these folders.

    After an interruption a worker may still be ending its chunk and writing the
    checkpoint (a cancelled Ray task runs on until then): its folder lock tells.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock to wait for
        return
    deadline = time.monotonic() + timeout
    for folder in folders:
        try:
            fd = os.open(folder, os.O_RDONLY)
        except OSError:
            continue  # never created: nobody writes there
        try:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() >= deadline:
                        return
                    time.sleep(0.02)
        finally:
            os.close(fd)


def finished_summary(config: dict[str, Any], out: Path) -> dict[str, Any] | None:
    """The summary of a finished run of ``config`` in ``out``, or None.

    Finished means a readable summary of this format version for the episodes asked
    for (under the workable search or the decision-cost search: a search that decided,
    with that budget per candidate or cost); anything else (none, torn, older, fewer episodes) is a run still to finish.
    """
    try:
        summary = json.loads((out / SUMMARY_FILE).read_text("utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("format_version") != FORMAT_VERSION:
        return None
    episodes = config["learning"]["episodes"]
    selection = summary.get("selection")
    if isinstance(selection, dict) and selection.get("rule") == "workable":
        done = selection.get("finished") is True and selection.get("probe_episodes") == episodes
        return summary if done else None
    costs = selection.get("decision_cost_search") if isinstance(selection, dict) else None
    if isinstance(costs, dict):  # decision_cost = "auto": a search that decided
        done = costs.get("finished") is True and costs.get("probe_episodes") == episodes
        return summary if done else None
    return summary if summary.get("episodes") == episodes else None


def train_or_resume(
    config: dict[str, Any], out: Path, progress: bool | None = False, **kwargs: Any
) -> dict[str, Any]:
    """Finish the run in ``out`` from whatever state it was left in, and return its summary.

    A finished run (its summary has the episodes asked for) is returned as it is; an
    interrupted one resumes from its checkpoint (or from episode 0, if it was killed
    before its first checkpoint).
    """
    summary = finished_summary(config, out)
    if summary is not None:
        return summary
    # A config.toml without a checkpoint is a run killed before its first checkpoint,
    # which resumes from episode 0.
    started = (out / CHECKPOINT_FILE).is_file() or (out / CONFIG_FILE).is_file()
    try:
        return train(config, out, resume=started, progress=progress, **kwargs)
    except WriteFailed as error:  # a sweep's run: the sweep resumes it
        raise error.but(then="run the same command again") from None


def save_figures(learner: SampledDataLearner, out: Path) -> None:
    """Save the dynamics figures, the workable search's tries (``selection.png``), a
    hold chosen per state's map (``holds.png``) and the decision-cost search's costs
    (``decision-cost.png``), as PNG under ``out/figures`` (each written atomically)."""
    per_state = learner.hold_rule != FIXED
    if getattr(learner, "dynamics", None) is None and learner.search_ is None and not per_state:
        return  # only these have figures; matplotlib is not worth importing
    import io as _bytes

    from sdql.learn.selection import report
    from sdql.plots.runs import dynamics_figures

    figures = dynamics_figures(learner) if getattr(learner, "dynamics", None) else {}
    if learner.search_ is not None:
        figures["selection"] = report.plot(learner.selection_summary())
    if learner.cost_search_ is not None:
        from sdql.plots.decision_cost import decision_cost_search

        search = learner.selection_summary()["decision_cost_search"]
        figures["decision-cost"] = decision_cost_search(search)
    if per_state:
        from sdql.plots.holds import hold_map

        figures["holds"] = hold_map(learner)
    if not figures:
        return
    folder = out / "figures"
    _io.make_folder(folder)
    for stem, fig in figures.items():
        buffer = _bytes.BytesIO()
        fig.savefig(buffer, format="png", dpi=100)
        _io.atomic_write_bytes(folder / f"{stem}.png", buffer.getvalue())


def _env_stepped(learner: Any) -> bool:
    """Whether a learner's plant steps are environment steps, not RK4 steps."""
    return not isinstance(learner, SDQL) or hasattr(learner.plant, "hold_bindings")


def summarize(learner: SampledDataLearner, config: dict[str, Any]) -> dict[str, Any]:
    return {
        "format_version": FORMAT_VERSION,
        "sdql_version": __version__,
        "name": config["name"],
        "seed": config["run"]["seed"],
        "best_sample_time": learner.best_sample_time_,
        "sample_time_values": {
            f"{t:g}": float(v)
            for t, v in zip(learner.sample_times, learner.v_sample_time_, strict=True)
        },
        "sample_time_visits": {
            f"{t:g}": int(v)
            for t, v in zip(learner.sample_times, learner.sample_time_visits_, strict=True)
        },
        "selection": learner.selection_summary(),
        "episodes": learner.episodes_,
        "decisions": learner.decisions_,
        # A plant step is an RK4 step in the compiled loop, an environment step in
        # Gymnasium and in a Gymnasium twin (a plant that holds T itself).
        ("env_steps" if _env_stepped(learner) else "rk4_steps"): int(
            learner.counters_[PLANT_STEPS]
        ),
        "wall_time_s": learner.wall_time_s_,
        "compile_time_s": learner.compile_time_s_,
        **(
            {"dynamics": learner.dynamics_results()}
            if isinstance(learner, SDQL) and learner.dynamics is not None
            else {}
        ),
    }


def evaluate_learner(
    learner: SampledDataLearner,
    config: dict[str, Any],
    episodes: int | None = None,
    sample_times: list[float] | None = None,
) -> dict[str, Any]:
    """Monte Carlo evaluation at the best T and at each configured extra T."""
    n = episodes or config["evaluation"]["episodes"]
    extra = config["evaluation"]["sample_times"] if sample_times is None else sample_times
    best = learner.evaluate(n).to_dict()
    result: dict[str, Any] = {"best": best}
    if extra:
        result["by_sample_time"] = {
            f"{t:g}": learner.evaluate(n, sample_time=t).to_dict() for t in extra
        }
    return result


def load_run(run_dir: Path) -> tuple[SampledDataLearner, dict[str, Any]]:
    """The learner and resolved config of a run folder."""
    config_path = run_dir / CONFIG_FILE
    try:
        if run_dir.exists() and not run_dir.is_dir():
            raise ConfigError(f"run folder {run_dir} is a file, not a folder")
        if not run_dir.is_dir():
            raise ConfigError(f"run folder {run_dir} does not exist")
        if not config_path.is_file():
            raise ConfigError(f"{run_dir} is not a run folder: {CONFIG_FILE} is missing")
        has_checkpoint = (run_dir / CHECKPOINT_FILE).is_file()
    except OSError as error:  # e.g. a folder without read or search permission
        reason = error.strerror or type(error).__name__
        raise ConfigError(f"run folder {run_dir} cannot be read ({reason})") from None
    config = resolve(read_toml_file(config_path, "run config"))
    learner = build_learner(config)
    if not has_checkpoint:
        raise ConfigError(f"{run_dir} has no {CHECKPOINT_FILE}")
    arrays, _ = read_checkpoint(run_dir / CHECKPOINT_FILE)
    learner.set_state_arrays(arrays)
    return learner, config
