"""Progress of a long command, on stderr: a bar on a terminal, one line per step in a log.

Every long command (``train``, ``sweep``, ``reproduce``, ``range``, ``allocate --train``,
``evaluate`` with many rollouts) shows its progress through a :class:`Reporter`, so a
terminal gets a tqdm bar and a pipe (a cluster's log) gets one line per finished run
(or checkpoint, or block of rollouts) that reads the same in every command::

    sdql sweep: 3/12 runs done, 0 failed, 41 s elapsed, ETA 2 min 03 s

The command that starts the work makes the reporter and shows it for as long as the
work runs (:func:`showing`); the layers below that fan work out
(:mod:`sdql.distribute`, the sweeps) report to :func:`current` when no one hands them
a callback, so a sweep nested in a command (the per-goal training of ``allocate
--train``, the rollouts of ``evaluate``) is seen without threading a callback through
every call. A reporter prints only in the process that made it: a forked worker that
inherits it stays silent.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, TextIO

#: Seconds between two lines saying a long step (a compile) is still under way.
TICK_S = 30.0

_CURRENT: contextvars.ContextVar[Reporter | None] = contextvars.ContextVar(
    "sdql_progress", default=None
)


def plural(count: int, word: str, many: str | None = None) -> str:
    """``1 seed``, ``3 seeds`` (``many`` for an irregular plural)."""
    return f"{count:,} {word if count == 1 else many or word + 's'}"


def percent(rate: float, digits: int = 1) -> str:
    """``rate`` as a percentage with ``digits`` decimals, or more where fewer would round
    a rate that is neither 0 nor 1 to 0% or 100%: 1999 of 2000 is ``99.95%``, never
    ``100.0%`` while a failure exists."""
    shown = f"{100.0 * rate:.{digits}f}"
    while 0.0 < rate < 1.0 and float(shown) in (0.0, 100.0) and digits < 12:
        digits += 1
        shown = f"{100.0 * rate:.{digits}f}"
    return shown + "%"


def outcome_counts(outcomes: dict[str, int]) -> str:
    """Episode outcomes in words, the most common first: ``1,999 timeouts, 1 boundary``."""
    words = {"goal": ("goal", "goals"), "boundary": ("boundary", "boundaries")}
    ranked = sorted(
        ((name, n) for name, n in outcomes.items() if n), key=lambda item: (-item[1], item[0])
    )
    if not ranked:
        return "no episodes"
    return ", ".join(plural(n, *words.get(name, (name, name + "s"))) for name, n in ranked)


def duration(seconds: float) -> str:
    """A short human duration: ``0.4 s``, ``42 s``, ``3 min 05 s``, ``2 h 07 min``."""
    if seconds < 10:
        return f"{seconds:.1f} s"
    whole = round(seconds)
    if whole < 60:
        return f"{whole} s"
    minutes, secs = divmod(whole, 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class Reporter:
    """``done`` of ``total`` items (runs, episodes, blocks), as a bar or as lines.

    Parameters
    ----------
    label : str
        What leads every line (``"sdql sweep"``, a config name).
    unit : str
        The item, singular (``"run"``, ``"episode"``).
    mode : {"bar", "lines", "off"} or None
        ``None``: a bar if ``stream`` is a terminal, else lines.
    rate : bool
        Show items per second (for episodes; runs come too slowly for a rate to help).
    stream : file or None
        Where to write; ``sys.stderr`` (looked up when writing) by default.
    write : callable or None
        Where each line goes instead of ``stream`` (a bar is still drawn on ``stream``):
        the run-folder runner hands its lines to :mod:`logging` this way, so the
        library prints none of them itself.

    Calling the reporter (``reporter(done, total, failed)``) is the
    :data:`sdql.distribute.Progress` callback. The rate and the ETA count only the
    items finished since the clock started (:meth:`restart`, e.g. once the loops are
    compiled), not those found finished from an earlier run. A call whose total differs
    from the last one's, or whose count went back, begins a new stage (``reproduce``
    runs its per-goal training as a second sweep).
    """

    def __init__(
        self,
        label: str,
        unit: str,
        mode: str | None = None,
        rate: bool = False,
        stream: TextIO | None = None,
        write: Callable[[str], None] | None = None,
    ):
        self.label = label
        self.unit = unit
        self.rate = rate
        self._stream = stream
        self._sink = write
        if mode is None:
            mode = "bar" if self.stream.isatty() else "lines"
        if mode not in ("bar", "lines", "off"):
            raise ValueError(f"progress mode must be bar, lines or off, got {mode!r}")
        self.mode = mode
        self._pid = os.getpid()
        self._bar: Any = None
        self.done = 0
        self.total: int | None = None
        self.failed: int | None = None
        self._base = 0  # items done when the clock started
        self._began = time.perf_counter()
        self._printed: tuple[int, int | None] | None = None

    @property
    def stream(self) -> TextIO:
        return self._stream if self._stream is not None else sys.stderr

    @property
    def active(self) -> bool:
        return self.mode != "off" and os.getpid() == self._pid

    def __call__(self, done: int, total: int, failed: int = 0) -> None:
        self.update(done, total, failed)

    def restart(self) -> None:
        """Start the clock of the rate and the ETA now, from the items done so far."""
        self._base = self.done
        self._began = time.perf_counter()
        if self._bar is not None:
            self._bar.reset(total=self.total)
            self._bar.update(self.done)

    def update(
        self,
        done: int,
        total: int | None = None,
        failed: int | None = None,
        line: bool = True,
        status: dict[str, str] | None = None,
    ) -> None:
        """``done`` items of ``total`` (None: unknown), ``failed`` of them failed.

        ``line=False`` moves the bar but prints no line (a run's chunks between its
        checkpoints); ``status`` adds ``key = value`` figures (the best T so far).
        """
        if not self.active:
            return
        if total != self.total or done < self.done:  # a new stage
            self.total, self.done = total, done
            self._close_bar()
            self.restart()
        self.done, self.failed = done, failed
        if self.mode == "bar":
            self._draw(status)
        elif line and self._printed != (done, total):
            self._printed = (done, total)
            self._write(self.line(status))

    def line(self, status: dict[str, str] | None = None) -> str:
        """The progress line as it stands."""
        of = "" if self.total is None else f"/{self.total}"
        count = self.total if self.total is not None else self.done
        parts = [
            f"{self.label}: {self.done}{of} {self.unit if count == 1 else self.unit + 's'} done"
        ]
        if self.failed is not None:
            parts.append(f"{self.failed:,} failed")
        elapsed = time.perf_counter() - self._began
        if self.rate:
            parts.append(f"{(self.done - self._base) / max(elapsed, 1e-9):,.0f} {self.unit}s/s")
        parts.append(f"{duration(elapsed)} elapsed")
        eta = self.eta()
        if eta is not None:
            parts.append(f"ETA {duration(eta)}")
        parts.extend(f"{key} = {value}" for key, value in (status or {}).items())
        return ", ".join(parts)

    def eta(self) -> float | None:
        """Seconds left at the rate since the clock started; None while unknown."""
        if self.total is None:
            return None
        finished = self.done - self._base
        if finished <= 0:
            return None
        elapsed = time.perf_counter() - self._began
        return max(self.total - self.done, 0) * elapsed / finished

    def note(self, text: str) -> None:
        """A line of its own, after the label (above the bar on a terminal)."""
        if not self.active:
            return
        text = f"{self.label}: {text}"
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            self._write(text)

    def say(self, status: dict[str, str] | None = None) -> None:
        """The progress line as it stands, as a line of its own (above the bar on a
        terminal), whatever the mode: ``learn(verbose=1, progress_bar=True)``."""
        if not self.active:
            return
        text = self.line(status)
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            self._write(text)

    def finish(self) -> None:
        """End the stage at the count reached: a stage that stopped short of its total
        (a workable search that decided early, a callback that stopped learning) shows
        that count as its total, so its bar ends full rather than stuck part way."""
        if not self.active or self.total is None or self.done >= self.total:
            return
        self.total = self.done
        if self._bar is not None:
            self._bar.total = self.done
            self._bar.refresh()

    @contextlib.contextmanager
    def ticking(self, what: str, every: float | None = None) -> Iterator[None]:
        """While the block runs (a compile), a line every ``every`` seconds
        (:data:`TICK_S`) saying ``what`` is still under way, in lines mode: a log then
        shows progress even through a step of minutes. A bar shows its own clock."""
        if not self.active or self.mode != "lines":
            yield
            return
        stop = threading.Event()
        began = time.perf_counter()

        def tick() -> None:
            while not stop.wait(TICK_S if every is None else every):
                self._write(f"{self.label}: {what}, {duration(time.perf_counter() - began)} so far")

        thread = threading.Thread(target=tick, name="sdql-progress", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()

    def close(self) -> None:
        self._close_bar()

    def _write(self, text: str) -> None:
        if self._sink is not None:
            self._sink(text)
        else:
            print(text, file=self.stream, flush=True)

    def _draw(self, status: dict[str, str] | None) -> None:
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total,
                initial=self.done,
                desc=self.label,
                unit=self.unit,
                file=self.stream,
                dynamic_ncols=True,
            )
        self._bar.update(self.done - self._bar.n)
        postfix = dict(status or {})
        if self.failed is not None:
            postfix = {"failed": str(self.failed), **postfix}
        if postfix:
            self._bar.set_postfix(postfix, refresh=False)
        self._bar.refresh()

    def _close_bar(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


@contextlib.contextmanager
def showing(reporter: Reporter) -> Iterator[Reporter]:
    """Make ``reporter`` the :func:`current` one for the block, and close it after."""
    token = _CURRENT.set(reporter)
    try:
        yield reporter
    finally:
        _CURRENT.reset(token)
        reporter.close()


def current() -> Reporter | None:
    """The reporter a command is showing in this process, or None."""
    reporter = _CURRENT.get()
    return reporter if reporter is not None and reporter.active else None


def note(text: str) -> None:
    """A line through the current reporter (nothing when none is shown)."""
    reporter = current()
    if reporter is not None:
        reporter.note(text)


def ticking(what: str) -> contextlib.AbstractContextManager[None]:
    """:meth:`Reporter.ticking` of the current reporter (nothing when none is shown)."""
    reporter = current()
    return reporter.ticking(what) if reporter is not None else contextlib.nullcontext()
