"""Fan independent tasks out to the local cores or to a Ray cluster.

Every parallel piece of sdql (sweeps, ``sdql reproduce``, per-goal agent training,
Monte Carlo evaluation) hands a module-level function and a list of picklable items to
:meth:`Backend.map`, and gets one :class:`Outcome` per item back, in item order. So a
result never depends on the backend, the number of workers or the order in which
tasks finish.

Two kinds of failure are kept apart:

* a task that **raises** is a failed task: its error is recorded and it is not
  retried (it would fail again);
* a task whose **worker is lost** (the process killed, the node gone) is retried once,
  on a fresh worker; a second loss is recorded as a failure that says what ended the
  worker (``WorkerLost: the worker died of SIGSEGV (at gufunc.py:263 in __call__) 2
  times on this task``).

A SIGINT or SIGTERM is a third case, an interruption (:mod:`sdql.interrupts`): a
worker that receives one lets its task stop at the next safe point (a run writes its
checkpoint) and reports it ``interrupted``; when the driver receives one, it passes it
on to its workers, waits for them to stop so, and raises
:class:`~sdql.errors.Interrupted`. Running the same work again resumes those runs.

Backends: :class:`SerialBackend` (in this process), :class:`PoolBackend` (a local
process pool, the default) and :class:`RayBackend` (the optional ``sdql[ray]`` extra).
"""

from __future__ import annotations

import faulthandler
import multiprocessing
import os
import re
import signal
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

import numpy as np

from sdql import interrupts, progress
from sdql.errors import ConfigError, Interrupted

#: How many times a task may run when its worker is lost (the first run and one retry).
MAX_ATTEMPTS = 2
#: Seconds the driver waits for interrupted workers to checkpoint and stop.
STOP_GRACE_S = 30.0
#: Seconds a pool worker is given to leave once told to, before it is killed.
LEAVE_GRACE_S = 5.0

#: ``progress(done, total, failed)`` after each finished task. Without one, a backend
#: reports to the command's reporter (:func:`sdql.progress.current`), if any.
Progress = Callable[[int, int, int], None]


@dataclass(frozen=True)
class Outcome:
    """What became of one task: its return value, or the error that ended it."""

    value: Any = None
    error: str | None = None
    interrupted: bool = False  # stopped by a signal to its worker; a re-run resumes it

    @property
    def ok(self) -> bool:
        return self.error is None


def spawn_seeds(root: int, n: int) -> list[int]:
    """``n`` independent 32-bit seeds from ``SeedSequence(root).spawn(n)``.

    The seeds depend on ``root`` and the position only, never on who runs what.
    """
    children = np.random.SeedSequence(root).spawn(n)
    return [int(child.generate_state(1, np.uint32)[0]) for child in children]


def _call(fn: Callable[[Any], Any], item: Any) -> tuple[str, Any]:
    # An exception of the task comes back as a value, so that only a lost worker
    # surfaces as an exception in the driver (and is retried). In the driver's own
    # process (SerialBackend) an interruption is the driver's and propagates.
    try:
        return "ok", fn(item)
    except Exception as error:
        return "error", _describe(error)


def _work(fn: Callable[[Any], Any], item: Any) -> tuple[str, Any]:
    # Runs in a worker process: a signal during the task interrupts it cleanly (a run
    # writes its checkpoint) rather than killing the worker.
    try:
        with interrupts.handled():
            return _call(fn, item)
    except Interrupted as error:
        return "interrupted", f"Interrupted: {error}; run the same command again to resume"


def _ray_work(fn: Callable[[Any], Any], item: Any) -> tuple[str, Any]:
    return _work(fn, item)  # Ray manages its workers


def _describe(error: BaseException) -> str:
    text = str(error).splitlines()[0] if str(error) else ""
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _settle(result: tuple[str, Any]) -> Outcome:
    status, payload = result
    if status == "ok":
        return Outcome(value=payload)
    return Outcome(error=payload, interrupted=status == "interrupted")


def _reporter(given: Progress | None) -> Progress | None:
    return given if given is not None else progress.current()


def _failed(outcomes: Sequence[Outcome | None]) -> int:
    return sum(o is not None and not o.ok for o in outcomes)


class Backend:
    """Runs ``fn(item)`` for every item; see the module docstring for failures."""

    #: Parallel workers this backend runs at most.
    workers: int = 1

    def map(
        self, fn: Callable[[Any], Any], items: Sequence[Any], progress: Progress | None = None
    ) -> list[Outcome]:
        raise NotImplementedError

    def close(self) -> None:
        """Release what the backend started (a no-op unless it started something)."""

    def describe(self) -> str:
        return type(self).__name__

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialBackend(Backend):
    """Every task in this process, one after the other."""

    def map(
        self, fn: Callable[[Any], Any], items: Sequence[Any], progress: Progress | None = None
    ) -> list[Outcome]:
        report = _reporter(progress)
        outcomes = []
        for i, item in enumerate(items):
            outcomes.append(_settle(_call(fn, item)))
            if report:
                report(i + 1, len(items), _failed(outcomes))
        return outcomes

    def describe(self) -> str:
        return "serial"


#: Names the local pool's start method when the code does not (a test whose workers
#: must inherit a patch asks for ``fork``).
START_METHOD_VARIABLE = "SDQL_START_METHOD"

#: True in a pool worker forked from a process that had imported torch: torch on more
#: than one thread there can hang (:func:`sdql.learn.network.torch_setup.threads`
#: refuses it).
FORKED_AFTER_TORCH = False


class PoolBackend(Backend):
    """A pool of ``workers`` local processes (default: one per core).

    On Linux the workers are forked, so they start with the parent's imports (while
    torch runs here on several threads, from a fork server instead: see ``_context``); the
    compiled loops they need come from numba's disk cache, which the sweep fills once
    before it fans out (:func:`sdql.experiments.sweep.compile_ahead`), so a spawned
    worker or a Ray worker on this machine loads them too instead of compiling.

    Each worker is a process with a pipe of its own and runs one task at a time, so a
    worker that dies (a crash in compiled code, the OOM killer) loses exactly its own
    task, and the others go on untouched. That task runs again on a fresh worker; lost
    twice, it fails with what ended the worker: the signal, or the exit status, and
    where in the Python code a crash happened (``faulthandler``'s innermost frame).
    """

    def __init__(self, workers: int | None = None, start_method: str | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        methods = multiprocessing.get_all_start_methods()
        if start_method is not None and start_method not in methods:
            raise ConfigError(
                f"start_method must be one of {', '.join(methods)}, got {start_method!r}"
            )
        self._start_method = start_method

    def _context(self) -> Any:
        """The start method of the workers started now: the one asked for (by the
        argument, else the environment variable ``SDQL_START_METHOD``), else fork, the
        cheapest, whose workers inherit the parent's state (a patch, an environment
        registered in-process), unless torch runs here on more than one thread: a
        worker forked then hangs in its first parallel operation on its copy of the
        parent's OpenMP team (tests/test_distribute.py), so it starts from a fork
        server, a process of its own that has not run torch. On one thread the team is
        never used, and a forked worker that keeps to one thread (``network.threads``,
        1 by default) runs."""
        methods = multiprocessing.get_all_start_methods()
        method = self._start_method or os.environ.get(START_METHOD_VARIABLE) or None
        if method is not None and method not in methods:
            raise ConfigError(
                f"{START_METHOD_VARIABLE} must be one of {', '.join(methods)}, got {method!r}"
            )
        if method is None:
            torch = sys.modules.get("torch")
            if "fork" not in methods:
                method = "spawn"
            elif torch is not None and torch.get_num_threads() > 1 and "forkserver" in methods:
                method = "forkserver"
            else:
                method = "fork"
        return multiprocessing.get_context(method)

    def describe(self) -> str:
        return f"local pool ({self.workers} workers)"

    def map(
        self, fn: Callable[[Any], Any], items: Sequence[Any], progress: Progress | None = None
    ) -> list[Outcome]:
        report = _reporter(progress)
        outcomes: list[Outcome | None] = [None] * len(items)
        attempts = [0] * len(items)
        pending = deque(range(len(items)))
        workers: list[_Worker] = []

        def settle(i: int, outcome: Outcome) -> None:
            outcomes[i] = outcome
            if report:
                report(sum(o is not None for o in outcomes), len(items), _failed(outcomes))

        try:
            while pending or any(w.task is not None for w in workers):
                for worker in [w for w in workers if w.task is None and not w.process.is_alive()]:
                    workers.remove(worker)  # it died idle, or left after an interruption
                    worker.leave()
                for worker in workers:
                    if worker.task is None and pending:
                        worker.give(pending.popleft(), fn, items)
                while pending and len(workers) < min(self.workers, len(items)):
                    workers.append(_Worker(self._context()))
                    workers[-1].give(pending.popleft(), fn, items)
                busy = [w for w in workers if w.task is not None]
                ready = set(wait([x for w in busy for x in (w.connection, w.process.sentinel)]))
                for worker in busy:
                    if worker.connection not in ready and worker.process.sentinel not in ready:
                        continue
                    i = worker.task
                    assert i is not None
                    result = worker.result()
                    if result is not None:
                        settle(i, _settle(result))
                        if result[0] == "interrupted":  # it leaves, as the signal says
                            workers.remove(worker)
                            worker.leave()
                        continue
                    # The worker died: its task is the one lost, and a fresh worker
                    # takes the next one.
                    workers.remove(worker)
                    attempts[i] += 1
                    if attempts[i] < MAX_ATTEMPTS:
                        pending.appendleft(i)
                    else:
                        times = "once" if attempts[i] == 1 else f"{attempts[i]} times"
                        settle(
                            i,
                            Outcome(
                                error=f"WorkerLost: the worker died of {worker.cause} "
                                f"{times} on this task"
                            ),
                        )
        except KeyboardInterrupt:
            _stop_workers(workers)
            raise
        finally:
            for worker in workers:
                worker.leave()
        return [o if o is not None else Outcome(error="not run") for o in outcomes]


class _Worker:
    """One pool worker: a process, the driver's end of its pipe, and the task it runs."""

    def __init__(self, context: Any):
        self.connection, child = context.Pipe()
        handle, fault_log = tempfile.mkstemp(prefix="sdql-worker-", suffix=".log")
        os.close(handle)
        self.fault_log = Path(fault_log)
        self.process = context.Process(
            target=_worker_main,
            args=(child, self.connection, str(fault_log), context.get_start_method()),
            daemon=False,
        )
        self.process.start()
        child.close()
        self.task: int | None = None
        self.cause = ""

    def give(self, i: int, fn: Callable[[Any], Any], items: Sequence[Any]) -> None:
        self.task = i
        try:
            self.connection.send((fn, items[i]))
        except (BrokenPipeError, ConnectionResetError):
            pass  # it died idle: the wait sees its sentinel, and the task goes again

    def result(self) -> tuple[str, Any] | None:
        """The task's result, or None if the worker died without one (``cause`` says how)."""
        try:
            if self.connection.poll():
                result: tuple[str, Any] = self.connection.recv()
                self.task = None
                return result
        except (EOFError, OSError):
            pass
        self.process.join(LEAVE_GRACE_S)
        self.cause = _death(self.process.exitcode, self.fault_log)
        self.leave()
        return None

    def leave(self) -> None:
        """Stop the worker (told, then killed if it stays) and remove its files."""
        if self.process.is_alive():
            try:
                self.connection.send(None)
            except OSError:
                pass
            self.process.join(LEAVE_GRACE_S)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
        self.connection.close()
        self.fault_log.unlink(missing_ok=True)


def _worker_main(connection: Any, driver_end: Any, fault_log: str, method: str = "fork") -> None:
    """A pool worker's life: tasks from the pipe, one at a time, until told to leave."""
    if driver_end is not None:
        driver_end.close()  # a forked worker's copy: the driver's end must be the driver's
    global FORKED_AFTER_TORCH
    # Forked from a driver whose torch was on one thread (PoolBackend._context): more
    # threads here would wait forever on the copy of a team the driver may have run.
    FORKED_AFTER_TORCH = method == "fork" and "torch" in sys.modules
    interrupts.reset()
    with open(fault_log, "w") as log:
        # A crash in compiled code writes the Python stack into the log, for the driver.
        # Disabled first: faulthandler enabled already (inherited) would only change its
        # file, keeping a handler that another library (Ray's) may have replaced since.
        faulthandler.disable()
        faulthandler.enable(file=log)
        try:
            _serve(connection)
        finally:
            faulthandler.disable()


def _serve(connection: Any) -> None:
    while True:
        try:
            task = connection.recv()
        except (EOFError, OSError, KeyboardInterrupt):  # the driver is gone, or Ctrl-C
            return
        if task is None:
            return
        fn, item = task
        result = _work(fn, item)
        try:
            connection.send(result)
        except (BrokenPipeError, ConnectionResetError):
            return
        except Exception as error:  # e.g. a result that cannot be pickled
            connection.send(("error", _describe(error)))
        if result[0] == "interrupted":
            return  # as the signal would have ended it


def _death(exitcode: int | None, fault_log: Path) -> str:
    """What ended a worker, in words: ``SIGSEGV (at gufunc.py:263 in __call__)``."""
    if exitcode is None:
        return "an unknown cause (it did not exit)"
    if exitcode < 0:
        try:
            cause = signal.Signals(-exitcode).name
        except ValueError:
            cause = f"signal {-exitcode}"
    else:
        cause = f"exit status {exitcode}"
    try:
        frames = re.findall(r'File "([^"]+)", line (\d+) in (\S+)', fault_log.read_text())
    except OSError:
        frames = []
    if frames:  # faulthandler lists the innermost frame first
        path, line, function = frames[0]
        cause += f" (at {'/'.join(Path(path).parts[-2:])}:{line} in {function})"
    return cause


def _stop_workers(workers: list[_Worker]) -> None:
    """Pass the driver's signal on to the busy workers and wait for their tasks to stop
    cleanly (a run writes its checkpoint); kill what is still running after
    :data:`STOP_GRACE_S`."""
    signum = interrupts.requested() or signal.SIGTERM
    busy = [w for w in workers if w.task is not None and w.process.is_alive()]
    for worker in busy:
        try:
            os.kill(worker.process.pid, signum)
        except ProcessLookupError:
            pass
    # The driver keeps recording signals meanwhile: a second Ctrl-C does not cut the wait.
    with interrupts.deferred():
        deadline = time.monotonic() + STOP_GRACE_S
        while busy and time.monotonic() < deadline:
            ends = [x for w in busy for x in (w.connection, w.process.sentinel)]
            ready = set(wait(ends, timeout=max(0.0, deadline - time.monotonic())))
            for worker in [w for w in busy if ready & {w.connection, w.process.sentinel}]:
                worker.result()  # read, so that a large result does not block its sender
                if worker.task is None:
                    worker.process.join(LEAVE_GRACE_S)
                busy.remove(worker)
        for worker in workers:
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()


class RayBackend(Backend):
    """Tasks on Ray: a local instance (``"local-ray"``) or a cluster (``"auto"``,
    ``"ray://host:port"``); ``None`` uses the Ray instance already initialised.

    Ray retries a task whose worker died once (``max_retries=1``); a task that raised
    is not retried. Only an instance this backend started is shut down by :meth:`close`.
    On a cluster, run folders are written on the node that runs them: give ``--out`` on
    a file system all nodes share, or collect the tables (they come back to the driver).
    """

    def __init__(self, address: str | None = None, workers: int | None = None):
        try:
            import ray
        except ImportError:
            raise ConfigError(
                f"--address {address or 'ray'} needs Ray, an optional extra: "
                "pip install 'sdql[ray]'"
            ) from None
        self._ray = ray
        self._started = False
        if address is not None and not ray.is_initialized():
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            try:
                if address == "local-ray":
                    ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, **options)
                else:
                    ray.init(address=address, **options)
            except ConnectionError as error:
                raise ConfigError(
                    f"--address {address}: no Ray cluster answers there ({_describe(error)}); "
                    "start one with `ray start --head` or use --address local-ray"
                ) from None
            self._started = True
            interrupts.reclaim()  # Ray's own SIGTERM handler would abort the driver
        elif not ray.is_initialized():
            raise ConfigError("RayBackend(None) needs ray.init() first, or an address")
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1)(_ray_work)
        self.address = address

    def describe(self) -> str:
        return f"ray ({self.address or 'current instance'}, {self.workers} CPUs)"

    def map(
        self, fn: Callable[[Any], Any], items: Sequence[Any], progress: Progress | None = None
    ) -> list[Outcome]:
        ray = self._ray
        report = _reporter(progress)
        refs = [self._remote.remote(fn, item) for item in items]
        index = {ref: i for i, ref in enumerate(refs)}
        outcomes: list[Outcome | None] = [None] * len(items)
        remaining = list(refs)
        try:
            while remaining:
                ready, remaining = ray.wait(remaining, num_returns=1)
                for ref in ready:
                    try:
                        outcomes[index[ref]] = _settle(ray.get(ref))
                    except ray.exceptions.RayError as error:  # worker or node lost twice
                        outcomes[index[ref]] = Outcome(error=f"WorkerLost: {_describe(error)}")
                    if report:
                        report(len(items) - len(remaining), len(items), _failed(outcomes))
        except KeyboardInterrupt:
            # ray.cancel raises KeyboardInterrupt in a running task through its SIGINT
            # handler, which the task installed (see _work): its run writes a checkpoint.
            for ref in remaining:
                ray.cancel(ref)
            with interrupts.deferred():
                ray.wait(remaining, num_returns=len(remaining), timeout=STOP_GRACE_S)
            raise
        return [o if o is not None else Outcome(error="not run") for o in outcomes]

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False


#: What ``--address`` accepts, for messages.
ADDRESSES = "local (the default), local-ray, auto or ray://HOST:PORT"


def make_backend(address: str | None = None, workers: int | None = None) -> Backend:
    """The backend for ``--address`` and ``--workers``; :class:`ConfigError` if invalid."""
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"--workers must be an integer >= 1, got {workers}")
    if address in (None, "local"):
        return SerialBackend() if workers == 1 else PoolBackend(workers)
    if address in ("local-ray", "auto") or address.startswith("ray://"):
        return RayBackend(address, workers)
    raise ConfigError(f"--address must be {ADDRESSES}, got {address!r}")
